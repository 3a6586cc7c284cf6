"""A bare MuJoCo loop to measure kinboot's evaluation on an :class:`~kinboot.sim.mujoco_robot.MjRobot` against.

:func:`record_mj_trial` plays a chromosome on an MjRobot and records the start state and, at every
command that kinboot's servo bank applied (``bank.apply_due``), the step index and the actuator
inputs it left behind: ``ctrl``, ``act`` and ``actuator_actrange``. :class:`BareMujoco` compiles
its own copy of the model (:func:`kinboot.sim.mjcf.build_model`), puts the start state in and
replays those inputs open loop, ``mujoco.mj_step(m, d, nstep=k)`` between the recorded command
steps: raw physics plus the one input write per command any controller needs. It lands on
kinboot's final torso position, so both do the same physics work.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from kinboot.learn.problem import SkillProblem
    from kinboot.sim.mujoco_robot import MjRobot

__all__ = ["BareMujoco", "MjRecordedTrial", "record_mj_trial"]

# the MjData inputs a trial starts from (besides the model's actuator ranges); those this MuJoCo lacks are skipped
_START_FIELDS = ("qpos", "qvel", "act", "ctrl", "qfrc_applied", "xfrc_applied", "mocap_pos", "mocap_quat",
                 "eq_active")


@dataclass
class MjRecordedTrial:
    """What kinboot set in MuJoCo in one trial: start state, and the actuator inputs at each command."""

    start: dict[str, np.ndarray]  # MjData fields at the first step (_START_FIELDS)
    actrange0: np.ndarray  # mj_model.actuator_actrange at the first step
    commands: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]  # (step index, ctrl, act, actuator_actrange)
    steps: int  # physics steps of the whole trial
    final_base_pos: tuple  # the torso's centre of mass at the end (MjRobot.base_pose)
    final_qpos: np.ndarray
    sim_s: float


def record_mj_trial(problem: SkillProblem, sim: MjRobot, chromosome: np.ndarray) -> MjRecordedTrial:
    """Play ``chromosome`` on ``sim`` and record the start state and the actuator inputs of every command."""
    if sim.step_hooks:
        raise ValueError("record_mj_trial: the simulator has step hooks (outside forces are not replayed)")
    bank, m, d = sim.bank, sim.mj_model, sim.mj_data
    dt = sim.config.timestep
    start: dict[str, Any] = {}
    commands: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
    apply_due = bank.apply_due

    def recording_apply_due(t: float) -> float:
        if not start:
            start.update({k: getattr(d, k).copy() for k in _START_FIELDS if hasattr(d, k)})
            start["_actrange"] = m.actuator_actrange.copy()
        n = len(bank.pending)
        due = apply_due(t)
        if len(bank.pending) != n:  # a command took effect at this step
            commands.append((int(round(t / dt)), d.ctrl.copy(), d.act.copy(), m.actuator_actrange.copy()))
        return due

    bank.apply_due = recording_apply_due  # type: ignore[method-assign]  # an instance attribute, removed below
    try:
        problem.play(sim, problem.targets(chromosome))
    finally:
        del bank.apply_due
    if not start:
        raise ValueError("record_mj_trial: the trial made no physics step")
    steps = int(round(sim.now() / dt))
    actrange0 = start.pop("_actrange")
    return MjRecordedTrial(start, actrange0, commands, steps, tuple(float(v) for v in sim.base_pose()[0]),
                           d.qpos.copy(), steps * dt)


class BareMujoco:
    """Raw MuJoCo: its own compiled copy of the simulator's model, replaying an :class:`MjRecordedTrial`."""

    def __init__(self, sim: MjRobot):
        from kinboot.core.urdf import read_urdf
        from kinboot.sim.mjcf import build_model
        from kinboot.sim.mujoco_import import mujoco

        self.mujoco = mujoco
        self.m = build_model(sim.model, sim.config)
        self.d = mujoco.MjData(self.m)
        self.root = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, read_urdf(sim.model.urdf_path).root)

    def differing_fields(self, other: Any) -> list[str]:
        """Names of the numeric model arrays in which ``other`` (an MjModel) differs from this copy,
        except the actuator ranges (the servo bank narrows them per command; the trial records them)."""
        out = []
        for name in dir(self.m):
            if name.startswith("_") or name == "actuator_actrange":
                continue
            a = getattr(self.m, name, None)
            if not isinstance(a, np.ndarray):
                continue
            b = getattr(other, name, None)
            if not isinstance(b, np.ndarray) or a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
                out.append(name)
        return out

    def run(self, trial: MjRecordedTrial) -> tuple[float, float, tuple, np.ndarray]:
        """Wall and CPU time (calling thread) of resetting the data and stepping the trial; the final
        torso centre of mass and joint positions (``qpos``)."""
        mj, m, d = self.mujoco, self.m, self.d
        t0, c0 = time.perf_counter(), time.thread_time()
        mj.mj_resetData(m, d)
        for name, v in trial.start.items():
            getattr(d, name)[:] = v
        m.actuator_actrange[:] = trial.actrange0
        step, done = mj.mj_step, 0
        for k, ctrl, act, rng in trial.commands:
            if k > done:
                step(m, d, nstep=k - done)
                done = k
            d.ctrl[:] = ctrl
            d.act[:] = act
            m.actuator_actrange[:] = rng
        if trial.steps > done:
            step(m, d, nstep=trial.steps - done)
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
        return wall, cpu, tuple(float(v) for v in d.xipos[self.root]), d.qpos.copy()
