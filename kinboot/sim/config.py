"""The physical settings of a simulated world: everything a calibration or screening may vary."""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from kinboot.sim.servo import ServoParams

__all__ = ["ENGINES", "SimConfig"]

ENGINES = ("pybullet", "mujoco")


@dataclass
class SimConfig:
    """Physical settings of the simulated world (everything a calibration or screening may vary)."""

    timestep: float = 1.0 / 240.0
    solver_iterations: int = 50
    gravity: float = 9.81
    ground_friction: float = 0.8
    foot_friction: float = 0.8
    mass_scale: float = 1.0  # multiplies every link mass (inertia scales with it)
    servo: ServoParams = field(default_factory=ServoParams)
    sensor_delay: float = 0.0  # s: read_positions returns the state this long ago (rounded to steps)
    self_collision: bool = True
    engine: str = "pybullet"  # physics engine: one of ENGINES

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise ValueError(f"SimConfig.engine must be one of {ENGINES}, got {self.engine!r}")

    def replace(self, **kw) -> SimConfig:
        """A copy with the given fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **kw)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (servo parameters nested)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SimConfig:
        """Inverse of :meth:`to_dict`; unknown fields are an error."""
        d = dict(d)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"SimConfig: unknown field(s) {sorted(unknown)}")
        servo = d.pop("servo", None)
        if servo is not None:
            snames = {f.name for f in dataclasses.fields(ServoParams)}
            bad = set(servo) - snames
            if bad:
                raise ValueError(f"SimConfig.servo: unknown field(s) {sorted(bad)}")
            d["servo"] = ServoParams(**servo)
        return cls(**d)
