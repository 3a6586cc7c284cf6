"""How fast kinboot learns, against the limits of its engine, measured side by side.

    python -m kinboot.bench --out bench.json            # full run (under 15 minutes on 2 cores)
    python -m kinboot.bench --out bench.json --quick    # tiny settings (the tests)

Prints one JSON report and writes it to ``--out`` (exit status 1 if a section failed; its error is
in ``errors`` and the other sections are still reported). Every figure is measured side by side in
the same run, interleaved and repeated, so its ratio holds on a noisy, shared machine; the report
gives the median with its spread beside it (``<key>_spread`` = inter-quartile range; quartiles,
min, max and every sample under ``details``). Sections:

* ``eval``: kinboot's evaluation of the stand-up seed individual (``SkillProblem.evaluate``, abort
  off) against a *bare pybullet loop* (:mod:`kinboot.bench.bare_loop`): the same URDF, world settings
  and start state, and the same per-step velocity-motor targets and force limits that kinboot's servo
  model sent, replayed open loop. It reproduces kinboot's final torso position (``bare_matches``).
  ``eval_ratio`` = bare / kinboot CPU time of the calling thread (1.0 = no overhead); a bare loop that
  also reads the joint states every step (``bare_reads``) shows the cost of reading
  (:mod:`kinboot.bench.evaluation`).
* ``generation``: one stand-up GA generation in process with and without early abort, on a
  2-process pool and on a local Dask cluster, with the CPU cores obtained and used by others
  (:mod:`kinboot.bench.generations`).
* ``ga``: :func:`kinboot.learn.archive.run_ga` (population 40, the default) on the 2-process pool; the
  GA's own time per generation as a share of the generation (:mod:`kinboot.bench.ga_overhead`).
* ``posture``: :func:`kinboot.bench.posture.bench_posture` on ``data/session_15min.csv`` (fresh
  subprocess: fit + reprojection time of PCA/LLE/Isomap for d = 1..8, peak RSS), repeated
  (:mod:`kinboot.bench.posture_session`).
* ``recorder``: the recorder on the virtual AX-12 bus (``python -m kinboot.hardware.virtualbus`` in its
  own process) at 20 Hz for 60 s, then the same loop on the bare clock without a bus (``clock_only``),
  the machine's own timing floor (:mod:`kinboot.bench.recorder`).
  ``python -m kinboot.bench --out r.json --sections recorder`` runs this section alone.

Machine information (CPU, cores, Python, pybullet, date) and the load average sampled during every
section are part of the report (:mod:`kinboot.bench.system`), as are the targets with pass / miss
flags (:mod:`kinboot.bench.report`).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from kinboot.bench.evaluation import bench_eval
from kinboot.bench.generations import bench_generations
from kinboot.bench.posture_session import bench_posture_session
from kinboot.bench.recorder import bench_recorder
from kinboot.bench.report import FORMAT, HEADLINE_KEYS, SPREAD_NOTE, check_targets, round_report, set_headline
from kinboot.bench.settings import FULL, QUICK, SECTIONS, BenchSettings
from kinboot.bench.system import LoadMonitor, log, machine_info

__all__ = ["FULL", "QUICK", "SECTIONS", "BenchSettings", "main", "run_benchmark"]


class _SectionRunner:
    """Runs one section at a time: its wall time and load go to ``load``, a failure to ``errors``."""

    def __init__(self, monitor: LoadMonitor):
        self.monitor = monitor
        self.load: dict[str, Any] = {}
        self.errors: dict[str, str] = {}

    def run(self, name: str, fn: Callable[[], Any]) -> Any:
        """``fn()``, or None when it raised (one broken section must not lose the others' figures)."""
        log(f"{name}: start (load average {os.getloadavg()[0]:.2f})")
        t0w, t0 = time.time(), time.perf_counter()
        try:
            return fn()
        except Exception as e:
            self.errors[name] = f"{type(e).__name__}: {e}"
            log(f"{name}: FAILED: {self.errors[name]}")
            return None
        finally:
            self.load[name] = {"wall_s": time.perf_counter() - t0, **self.monitor.window(t0w, time.time())}
            log(f"{name}: done in {self.load[name]['wall_s']:.1f} s")


def _chosen_sections(settings: BenchSettings, sections: Sequence[str]) -> list[str]:
    """The sections to run, in report order (the GA needs the generation section's pool)."""
    bad = set(sections) - set(SECTIONS)
    if bad:
        raise ValueError(f"run_benchmark: unknown section(s) {sorted(bad)}; choose from {SECTIONS}")
    if "ga" in sections and "generation" not in sections:  # the GA runs on the generation section's pool
        sections = [*sections, "generation"]
    if settings.population < 2:
        raise ValueError(f"BenchSettings.population must be >= 2, got {settings.population}")
    return [x for x in SECTIONS if x in sections]


def _run_sim_sections(settings: BenchSettings, sections: list[str], runner: _SectionRunner,
                      report: dict[str, Any], details: dict[str, Any]) -> None:
    """The eval, generation and ga sections, on one stand-up problem and simulator."""
    from kinboot.learn.config import EvolveConfig
    from kinboot.learn.ga import GeneticAlgorithm
    from kinboot.learn.problem import SkillProblem
    from kinboot.sim import SimRobot

    kw: dict[str, Any] = {} if settings.trial_s is None else {"trial_s": settings.trial_s}
    cfg_abort = EvolveConfig(skill="standup", population=settings.population, seed=settings.seed, **kw)
    cfg_noabort = dataclasses.replace(cfg_abort, abort=False)
    problem = SkillProblem(cfg_noabort)
    sim = SimRobot(problem.model, config=problem.sim_config)  # the pybullet sections (the bare loop is pybullet)
    try:
        if "eval" in sections and (e := runner.run("eval", lambda: bench_eval(settings, problem, sim))):
            details["eval"] = e
            set_headline(report, "eval_ratio", e["eval_ratio"])
            set_headline(report, "eval_ratio_wall", e["eval_ratio_wall"])
            set_headline(report, "sim_s_per_wall_s", e["sim_s_per_wall_s"])
        if "generation" in sections or "ga" in sections:
            ga0 = GeneticAlgorithm(cfg_abort.ga_config(), [problem.seed_chromosome], problem.lower, problem.upper)
            population = ga0.ask()
            out = runner.run("generation", lambda: bench_generations(settings, cfg_abort, problem, sim, population,
                                                                     with_ga="ga" in sections))
            if out:
                gen, ga = out
                details["generation"] = gen
                set_headline(report, "scaling_2_workers", gen["scaling_2_workers"])
                if "scaling_dask_2_workers" in gen:
                    set_headline(report, "scaling_dask_2_workers", gen["scaling_dask_2_workers"])
                set_headline(report, "abort_saving", gen["abort_saving"])
                if ga is not None:
                    details["ga"] = ga
                    set_headline(report, "ga_overhead_share", ga["ga_overhead_share"])
    finally:
        sim.close()


def _report_posture(report: dict[str, Any], details: dict[str, Any], p: dict[str, Any]) -> None:
    details["posture"] = p
    set_headline(report, "posture_18k_s", p["posture_s"])
    set_headline(report, "posture_18k_peak_gib", p["peak_gib"])
    report["posture_frames"] = p["frames"]


def _report_recorder(report: dict[str, Any], details: dict[str, Any], r: dict[str, Any]) -> None:
    details["recorder"] = r
    set_headline(report, "recorder_p99_ms", None, r["period_error_p99_ms"])
    report["recorder_p99_ms_spread"] = r["p99_ms_per_window"]["iqr"]
    report["recorder_median_ms"] = r["period_error_median_ms"]
    report["recorder_samples"] = r["samples"]
    report["recorder_expected_samples"] = r["expected_samples"]
    report["recorder_achieved_hz"] = r["achieved_rate_hz"]
    report["recorder_late_ticks"] = r["late_ticks"]
    report["recorder_max_lag_ms"] = r["max_lag_ms"]


def run_benchmark(settings: BenchSettings = FULL, sections: Sequence[str] = SECTIONS) -> dict[str, Any]:
    """Run the chosen sections and return the report (see the module docstring)."""
    chosen = _chosen_sections(settings, sections)
    t_start = time.perf_counter()
    report: dict[str, Any] = {"format": FORMAT, "machine": machine_info(),
                              "settings": dataclasses.asdict(settings), "sections": list(chosen)}
    details: dict[str, Any] = {}
    for key in HEADLINE_KEYS:
        report[key], report[f"{key}_spread"] = None, None
    with LoadMonitor() as mon:
        runner = _SectionRunner(mon)
        if any(x in chosen for x in ("eval", "generation", "ga")):
            _run_sim_sections(settings, chosen, runner, report, details)
        if "posture" in chosen and (p := runner.run("posture", lambda: bench_posture_session(settings))):
            _report_posture(report, details, p)
        if "recorder" in chosen and (r := runner.run("recorder", lambda: bench_recorder(settings))):
            _report_recorder(report, details, r)
    report["errors"] = runner.errors
    report["targets"] = check_targets(report)
    report["load"] = {"overall": mon.overall(), "sections": runner.load}
    report["details"] = details
    report["spread"] = SPREAD_NOTE
    report["wall_s"] = time.perf_counter() - t_start
    return round_report(report)


def main(argv: list[str] | None = None) -> int:
    """``python -m kinboot.bench``: run the benchmark, print the JSON report and write it to ``--out``."""
    ap = argparse.ArgumentParser(prog="python -m kinboot.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, type=Path, help="write the JSON report here")
    ap.add_argument("--quick", action="store_true", help="tiny settings (seconds; figures are not meaningful)")
    ap.add_argument("--sections", default=",".join(SECTIONS),
                    help=f"comma-separated subset of {','.join(SECTIONS)} (default: all)")
    ap.add_argument("--no-dask", action="store_true", help="skip the local Dask cluster")
    args = ap.parse_args(argv)
    sections = [x.strip() for x in args.sections.split(",") if x.strip()]
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        ap.error(f"--sections: unknown {unknown}; choose from {','.join(SECTIONS)}")
    settings = QUICK if args.quick else FULL
    if args.no_dask:
        settings = dataclasses.replace(settings, dask=False)
    if args.out.parent and not args.out.parent.exists():
        ap.error(f"--out: folder {args.out.parent} does not exist")
    report = run_benchmark(settings, sections)
    report["quick"] = bool(args.quick)
    text = json.dumps(report, indent=1, allow_nan=False)
    args.out.write_text(text + "\n")
    print(text)
    return 1 if report["errors"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
