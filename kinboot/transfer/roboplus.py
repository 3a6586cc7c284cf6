"""RoboPlus motion files played in the simulator: does a page chain end standing, how far does it walk?

A *chain* is one or more start pages played one after the other, each following its ``next``
links as the controller does (:func:`kinboot.data.mtn.mtn_to_motion`), cut at ``max_chain_s`` when
the links loop (a walk). The robot starts in one of the :data:`START_POSES` and the first step moves
it from there, as on the robot after power-on; ``"first"`` places it standing in the first step's
posture instead. After the motion the last posture is held ``hold_s`` s.

:func:`play_chain` returns a :class:`ChainResult`: ends standing (head at >= ``stand_fraction`` of a
reference head height and the torso within ``stand_tilt_deg`` of vertical through the whole hold),
forward distance and turn (along the torso's heading at the start of the motion), the largest tilt,
a fall flag and the joints whose targets the joint limits clamp. :func:`success_rate` plays a
chain in several (e.g. perturbed) simulators.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kinboot.core.robotmodel import RobotModel
from kinboot.core.rollout import FALLEN_HEAD, FALLEN_TILT, Rollout
from kinboot.data.mtn import (
    MotionFile,
    MtnPlaybackError,
    motion_to_mtn,
    mtn_to_motion,
    read_mtn,
    step_starts,
    write_mtn,
)
from kinboot.sim import SimConfig, SimulatedRobot, make_sim

__all__ = ["START_POSES", "ChainResult", "chain_targets", "clamped_joints", "demo_motion_file", "heading",
           "load_motion", "motion_in_trial", "play_chain", "resolve_pages", "results_table", "success_rate"]

START_POSES = ("standing", "lying_front", "lying_back", "first")
Chain = int | str | Sequence[int | str]


@dataclass
class ChainResult:
    """What one page chain did in the simulator (angles in degrees, distances in metres)."""

    pages: list[int]
    names: list[str]
    start: str
    speed: float
    motion_s: float
    ends_standing: bool
    head_end_m: float
    head_max_m: float
    tilt_end_deg: float
    max_tilt_deg: float
    distance_m: float
    turn_deg: float
    fell: bool
    clamped: dict[str, float]
    rollout: Rollout = field(repr=False)
    times: np.ndarray = field(repr=False)
    targets: np.ndarray = field(repr=False)
    step_times: np.ndarray = field(repr=False)

    def row(self) -> dict[str, object]:
        """The figures as one table row (no arrays)."""
        skip = {"rollout", "times", "targets", "step_times"}
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in skip}
        out["pages"] = "+".join(map(str, self.pages))
        out["names"] = " + ".join(self.names)
        out["clamped"] = ", ".join(f"{j} {v:.3f}" for j, v in self.clamped.items()) or "-"
        return out


def load_motion(motion: MotionFile | str | Path) -> MotionFile:
    """A MotionFile as given, or read from a path."""
    return motion if isinstance(motion, MotionFile) else read_mtn(motion)


def resolve_pages(motion: MotionFile, pages: Sequence[Chain] | None = None) -> list[list[int]]:
    """Chains of page numbers from numbers, names (case-insensitive) or sequences of them; None =
    every page with steps that no other page's ``next`` leads to (each chain once)."""
    if pages is None:
        used = [p for p in motion.pages if p.steps]
        reached = {p.next for p in used if p.next}
        return [[p.number] for p in used if p.number not in reached]
    by_name: dict[str, int] = {}
    for p in motion.pages:
        if p.steps and p.name.strip():
            by_name.setdefault(p.name.strip().lower(), p.number)
    where = motion.source or "motion"

    def number(item: int | str) -> int:
        if isinstance(item, int | np.integer) or (isinstance(item, str) and item.strip().isdigit()):
            n = int(item)
            if motion.page(n).is_empty:
                raise MtnPlaybackError(f"{where}: page {n} has no steps")
            return n
        key = str(item).strip().lower()
        if key not in by_name:
            raise MtnPlaybackError(f"{where}: no page named {item!r} (pages: {sorted(by_name)})")
        return by_name[key]

    return [[number(i) for i in ([c] if isinstance(c, int | str) else c)] for c in pages]


def _scaled(motion: MotionFile, speed: float) -> MotionFile:
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed factor must be a positive number, got {speed!r}")
    if speed == 1.0:
        return motion
    pages = [dataclasses.replace(p, speed_rate=p.speed_rate * speed) for p in motion.pages]
    return dataclasses.replace(motion, pages=pages)


def chain_targets(motion: MotionFile, chain: Sequence[int], model: RobotModel, start_q: np.ndarray | None,
                  rate_hz: float = 20.0, max_chain_s: float = 20.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, joint goals (T, J), start times of the steps) of the pages of ``chain`` played in turn,
    each from where the previous one ended (``start_q`` before the first; None = already there)."""
    parts_t: list[np.ndarray] = []
    parts_q: list[np.ndarray] = []
    steps: list[float] = []
    t0, q_prev = 0.0, start_q
    for number in chain:
        t, q = mtn_to_motion(motion, model, number, rate_hz=rate_hz, start_q=q_prev, max_duration_s=max_chain_s)
        keep = slice(1, None) if parts_t else slice(None)  # a page's first sample repeats the last one
        parts_t.append(t[keep] + t0)
        parts_q.append(q[keep])
        steps.extend(step_starts(motion, number, max_duration_s=max_chain_s, rate_hz=rate_hz) + t0)
        t0, q_prev = parts_t[-1][-1], q[-1]
    return np.concatenate(parts_t), np.concatenate(parts_q), np.asarray(steps)


def clamped_joints(model: RobotModel, q: np.ndarray) -> dict[str, float]:
    """Joint -> largest excess (rad) of ``q`` beyond its limits, for joints the limits clamp."""
    over = np.maximum(q - model.upper, model.lower - q).max(axis=0)
    return {n: round(float(v), 4) for n, v in zip(model.joint_names, over) if v > 1e-6}


def heading(quat: np.ndarray) -> float:
    """Yaw (rad) the torso faces: its forward (x) axis on the floor, with the pitch undone, so a robot
    lying on its back faces where its feet point (where it faces once it has sat up) and one lying
    face-down where its head points; well defined at 90 deg of pitch, where x alone is vertical."""
    x, y, z, w = (float(v) for v in quat)
    fx, fy, fz = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)  # body x in the world
    ux, uy = 2 * (x * z + w * y), 2 * (y * z - w * x)  # body z (up) on the floor
    return math.atan2(fy - fz * uy, fx - fz * ux)


def play_chain(sim: SimulatedRobot, motion: MotionFile | str | Path, chain: Chain, start: str = "standing",
               speed: float = 1.0, hold_s: float = 3.0, rate_hz: float = 20.0, max_chain_s: float = 20.0,
               reference_head_z: float | None = None, stand_fraction: float = 0.85,
               stand_tilt_deg: float = 20.0) -> ChainResult:
    """Play one chain in ``sim`` from ``start`` (one of :data:`START_POSES`) and measure it.

    ``reference_head_z`` (default: the robot standing in its initial pose) sets the height "ends
    standing" is judged against; ``speed`` multiplies every page's speed rate."""
    if start not in START_POSES:
        raise ValueError(f"start must be one of {START_POSES}, got {start!r}")
    mf = _scaled(load_motion(motion), speed)
    pages = resolve_pages(mf, [chain])[0]
    model = sim.model
    start_q = None if start == "first" else model.initial_pose
    times, q, step_t = chain_targets(mf, pages, model, start_q, rate_hz, max_chain_s)
    clamped = clamped_joints(model, q)
    base = "standing" if start == "first" else start
    ro = sim.rollout(q, control_hz=rate_hz, start=model.clip(q[0]) if start_q is None else start_q,
                     base=base, hold_s=hold_s)
    return _measure(ro, pages, mf, start, speed, times, q, step_t, clamped, hold_s, rate_hz,
                    reference_head_z or ro.standing_head_z, stand_fraction, stand_tilt_deg)


def _measure(ro: Rollout, pages: list[int], mf: MotionFile, start: str, speed: float, times: np.ndarray,
             q: np.ndarray, step_t: np.ndarray, clamped: dict[str, float], hold_s: float, rate_hz: float,
             ref_z: float, stand_fraction: float, stand_tilt_deg: float) -> ChainResult:
    n_hold = max(1, int(round(hold_s * rate_hz)))
    tilt_deg = np.degrees(ro.tilt)
    held = slice(max(0, len(ro.t) - n_hold), None)
    stands = bool(np.all(ro.head_z[held] >= stand_fraction * ref_z) and np.all(tilt_deg[held] <= stand_tilt_deg))
    h0 = heading(ro.base_quat[0])
    d = ro.base_pos[-1, :2] - ro.base_pos[0, :2]
    turn = (heading(ro.base_quat[-1]) - h0 + math.pi) % (2 * math.pi) - math.pi
    fell = bool(np.any((ro.tilt > FALLEN_TILT) | (ro.head_z < FALLEN_HEAD * ro.standing_head_z))) \
        if start in ("standing", "first") else bool(ro.fell)
    return ChainResult(
        pages=pages, names=[mf.page(p).name.strip() for p in pages], start=start, speed=speed,
        motion_s=float(times[-1]), ends_standing=stands, head_end_m=float(ro.head_z[-1]),
        head_max_m=float(ro.head_z.max()), tilt_end_deg=float(tilt_deg[-1]), max_tilt_deg=float(tilt_deg.max()),
        distance_m=float(d[0] * math.cos(h0) + d[1] * math.sin(h0)), turn_deg=math.degrees(turn), fell=fell,
        clamped=clamped, rollout=ro, times=times, targets=q, step_times=step_t)


def success_rate(configs: Sequence[SimConfig], model: RobotModel, motion: MotionFile | str | Path, chain: Chain,
                 succeeded: Callable[[ChainResult], bool], **play: object) -> tuple[float, list[ChainResult]]:
    """Share of ``configs`` (e.g. perturbed simulators) in which ``succeeded(result)`` holds."""
    mf = load_motion(motion)
    results = []
    for config in configs:
        with make_sim(model, config=config) as sim:
            results.append(play_chain(sim, mf, chain, **play))  # type: ignore[arg-type]
    ok = [bool(succeeded(r)) for r in results]
    return (float(np.mean(ok)) if ok else float("nan")), results


def results_table(results: Sequence[ChainResult]) -> list[dict[str, object]]:
    """Rows for a pandas DataFrame: one per chain."""
    return [r.row() for r in results]


def demo_motion_file(demos: Sequence[tuple[str, np.ndarray, np.ndarray]], model: RobotModel,
                     path: str | Path, tolerance_rad: float = 0.02) -> tuple[Path, dict[str, int]]:
    """Write a motion file of the project's own making: each ``(name, times, q)`` exported as a
    chain of pages (after the previous chain's pages), clipped to the joint limits. Returns the
    path and the first page of each chain by name."""
    mf: MotionFile | None = None
    first: dict[str, int] = {}
    page = 1
    for name, times, q in demos:
        mf = motion_to_mtn(np.asarray(times) - times[0], q, model, start_page=page, name=name,
                           tolerance_rad=tolerance_rad, clip=True, base=mf)
        first[name] = page
        page = max(mf.meta["pages"]) + 1
    if mf is None:
        raise ValueError("demo_motion_file: no motions given")
    return write_mtn(mf, path), first


def motion_in_trial(problem: Any, sim: SimulatedRobot, motion: MotionFile | str | Path, chain: Chain,
                    speed: float = 1.0) -> tuple[Rollout, float, dict[str, Any]]:
    """A motion file's chain scored as one trial of a skill problem (:class:`kinboot.learn.problem.SkillProblem`):
    the same start (the demonstration's first posture and placement), lead-in, trial length, abort
    rule and fitness as every evolved individual. Returns (rollout, fitness, info)."""
    mf = _scaled(load_motion(motion), speed)
    pages = resolve_pages(mf, [chain])[0]
    _, q, _ = chain_targets(mf, pages, problem.model, problem.start_posture,
                            rate_hz=problem.cfg.control_hz, max_chain_s=problem.trial_s)
    ro = problem.play(sim, problem.model.clip(q))
    fitness, info = problem.score(ro)
    return ro, fitness, info
