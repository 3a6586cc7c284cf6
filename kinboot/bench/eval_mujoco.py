"""The ``eval_mujoco`` section: kinboot's evaluation of one individual on MuJoCo against a bare MuJoCo loop.

The counterpart of :mod:`kinboot.bench.evaluation` for the MuJoCo engine: the stand-up seed
individual is evaluated by ``SkillProblem.evaluate`` (abort off) on an
:class:`~kinboot.sim.mujoco_robot.MjRobot`; the actuator inputs kinboot set at each command are
replayed by :class:`~kinboot.bench.bare_mujoco.BareMujoco` on its own model copy, interleaved in
ABBA order. ``eval_ratio`` = bare / kinboot CPU time of the calling thread (1.0 = no overhead);
``bare_matches_mujoco``: the bare loop lands on kinboot's final torso position (to 1e-9 m).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from kinboot.bench.bare_mujoco import BareMujoco, MjRecordedTrial, record_mj_trial
from kinboot.bench.evaluation import abba_rounds, timed_evaluation, timing_figures

if TYPE_CHECKING:
    from kinboot.learn.problem import SkillProblem
    from kinboot.sim.mujoco_robot import MjRobot

__all__ = ["MATCH_ATOL", "bench_eval_mujoco"]

MATCH_ATOL = 1e-9  # m: the bare loop's final torso position must agree with kinboot's this closely


def _interleaved_times(repeats: int, problem: SkillProblem, sim: MjRobot, chrom: np.ndarray,
                       trial: MjRecordedTrial, bare: BareMujoco) -> tuple[dict[str, np.ndarray],
                                                                          dict[str, np.ndarray], list[float]]:
    """Wall and CPU seconds of kinboot and the bare loop over ``repeats`` ABBA rounds; the bare loop's
    largest deviation from kinboot's final torso position in each round."""
    errors = []

    def run(what: str) -> tuple[float, float]:
        if what == "kin":
            return timed_evaluation(problem, sim, chrom)
        w, c, final, _ = bare.run(trial)
        errors.append(float(np.max(np.abs(np.subtract(final, trial.final_base_pos)))))
        return w, c

    W, C = abba_rounds(("kin", "bare"), repeats, run)
    return W, C, errors


def bench_eval_mujoco(repeats: int, problem: SkillProblem, sim: MjRobot) -> dict[str, Any]:
    """kinboot's evaluation of the seed individual on ``sim`` vs the bare MuJoCo loop, interleaved."""
    chrom = problem.seed_chromosome
    problem.evaluate(chrom, sim)  # warm-up
    bare = BareMujoco(sim)
    trial = record_mj_trial(problem, sim, chrom)
    changed = bare.differing_fields(sim.mj_model)
    if changed:
        raise ValueError(f"eval_mujoco: the simulator's model differs from a fresh build in {changed} "
                         "(the bare loop replays a world with the servos' torque on)")
    _, _, first, qpos = bare.run(trial)  # warm-up
    W, C, errors = _interleaved_times(repeats, problem, sim, chrom, trial, bare)
    return {
        **timing_figures(W, C, trial.sim_s, trial.steps),
        "commands": len(trial.commands),
        "torso_moved_m": float(np.linalg.norm(trial.final_qpos[:3] - trial.start["qpos"][:3])),  # root link origin
        "bare_max_error_m": float(max([*errors, float(np.max(np.abs(np.subtract(first, trial.final_base_pos))))])),
        "bare_qpos_max_error": float(np.max(np.abs(qpos - trial.final_qpos))),
        "bare_matches_mujoco": bool(all(e <= MATCH_ATOL for e in errors)
                                    and np.allclose(first, trial.final_base_pos, rtol=0, atol=MATCH_ATOL)),
    }
