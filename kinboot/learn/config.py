"""One evolution experiment as a dataclass, :class:`EvolveConfig` (saved as config.json in the run folder)."""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

from kinboot.learn.ga import GAConfig
from kinboot.learn.skills import SKILLS, STANDUP
from kinboot.sim.config import ENGINES

__all__ = ["EvolveConfig"]


@dataclass
class EvolveConfig:
    """One evolution experiment (saved as config.json in the run folder)."""

    skill: str = "standup"  # a name in kinboot.learn.skills.SKILLS: "standup" | "walk"
    demo: str | list = "data/standup_demo.csv"  # one demonstration file, or several of the same skill
    robot: str | None = None  # robot folder; None = robots/bioloid_typea
    posture_method: str = "pca"
    latent_dim: int = 4
    n_control_points: int = 25
    latent_margin: float = 0.25  # latent bounds: data range widened by this fraction per side
    max_gap_factor: float = 3.0  # a time gene may stretch to this many times the seed's mean gap
    control_hz: float = 20.0  # commands per second (one sync write per tick on hardware)
    trial_s: float | None = None  # fixed trial length; None = the skill's (demo length + hold / 8 s walk)
    hold_s: float = STANDUP.hold_s  # stand-up: the last posture is held this long inside the trial (it must stand)
    lead_in_s: float = 0.5  # from the demonstration's first posture to the motion's, before the motion
    fitness: str | None = None  # "module:function" of a rollout; None = the skill's
    abort: bool = True  # early abort of clearly failed trials
    population: int = 40
    generations: int = 40
    seed: int = 0
    ga: dict = field(default_factory=dict)  # further GAConfig fields (elite, mutation_sigma, ...)
    workers: int = 2
    engine: str = "pybullet"  # physics engine of the trials: "pybullet" | "mujoco" (kinboot.sim.ENGINES)

    def __post_init__(self) -> None:
        if self.skill not in SKILLS:
            raise ValueError(f"EvolveConfig.skill must be one of {sorted(SKILLS)}, got {self.skill!r}")
        if self.engine not in ENGINES:
            raise ValueError(f"EvolveConfig.engine must be one of {ENGINES}, got {self.engine!r}")

    def ga_config(self) -> GAConfig:
        return GAConfig(population=self.population, max_generations=self.generations, seed=self.seed, **self.ga)

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> EvolveConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"EvolveConfig: unknown field(s) {sorted(unknown)}")
        return cls(**d)
