"""The main job: run the notebook sequence headless with papermill into a fresh ``runs/`` folder.

    python -m kinboot.mainjob            # full settings, on the shipped data
    python -m kinboot.mainjob --quick    # tiny settings (what the tests run)
    python -m kinboot.mainjob --engine mujoco   # every notebook that simulates (00, 03-07) in MuJoCo

Each notebook writes its figures and ``summary.json`` into ``<run>/<notebook name>/`` and the
executed notebook beside them; ``<run>/summary.json`` collects every notebook's summary.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from kinboot.paths import notebooks_dir
from kinboot.sim.config import ENGINES

__all__ = ["STEPS", "TINY_GA", "Step", "available_steps", "main", "run_notebook", "step_params"]


@dataclass
class Step:
    """One notebook of the main job: its parameters for a full and a quick run, and outputs of earlier ones it reads."""
    notebook: str
    params: dict = field(default_factory=dict)  # full run
    quick: dict = field(default_factory=dict)  # overrides for tests / --quick
    needs: dict = field(default_factory=dict)  # param -> (earlier notebook, sub-path) to wire outputs in
    engine: bool = False  # the notebook has an ``engine`` parameter (the physics engine it simulates in)


TINY_GA = dict(population=4, generations=2, workers=1)

STEPS: list[Step] = [
    Step("00_robot_tour.ipynb", engine=True),
    Step("01_record_demonstration.ipynb", quick=dict(source="sim")),
    Step("02_posture_models.ipynb", params={"demo": "../data/session_15min.csv"},
         quick={"demo": "../data/standup_demo.csv", "max_frames": 1500, "max_dim": 4, "map_grid": 2}),
    Step("03_evolve_standup.ipynb", quick=dict(TINY_GA, n_control_points=8), engine=True),
    Step("04_evolve_walk.ipynb", quick=dict(TINY_GA, n_control_points=6), engine=True),
    Step("05_transfer.ipynb", quick=dict(n_sims=2, workers=1, play_s=1.0, n_replay_sims=1),
         needs={"run_dir": ("04_evolve_walk.ipynb", "run")}),
    Step("06_calibrate_simulator.ipynb", quick=dict(quick=True), engine=True),
    Step("07_roboplus_motions.ipynb", params=dict(n_sims=8), quick=dict(filmstrip_chains=1, hold_s=1.0, n_sims=2),
         engine=True),
]


def available_steps() -> list[Step]:
    """The steps whose notebook exists (a wheel install may ship fewer)."""
    return [s for s in STEPS if (notebooks_dir() / s.notebook).is_file()]


def step_params(step: Step, out_dir: Path, run_dir: Path, quick: bool, engine: str | None = None) -> dict:
    """The papermill parameters of ``step``: full or quick settings, wired inputs, ``out_dir`` and, for
    a notebook that simulates, ``engine`` (None: the notebook's own default)."""
    p = dict(step.params)
    if quick:
        p.update(step.quick)
    if engine is not None and step.engine:
        p["engine"] = engine
    for name, (nb, sub) in step.needs.items():
        p[name] = str(run_dir / Path(nb).stem / sub)
    p["out_dir"] = str(out_dir)
    return p


def run_notebook(step: Step, run_dir: Path, quick: bool = False, kernel: str = "python3",
                 engine: str | None = None) -> dict:
    """Execute one notebook with papermill; returns its summary.json (raises if it fails)."""
    import papermill as pm

    out_dir = run_dir / Path(step.notebook).stem
    out_dir.mkdir(parents=True, exist_ok=True)
    params = step_params(step, out_dir, run_dir, quick, engine)
    t0 = time.time()
    pm.execute_notebook(str(notebooks_dir() / step.notebook), str(out_dir / step.notebook), parameters=params,
                        kernel_name=kernel, cwd=str(notebooks_dir()), progress_bar=False)
    summary_path = out_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    summary["_wall_s"] = round(time.time() - t0, 1)
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command line entry point (``python -m kinboot.mainjob``); returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny settings (as in the tests)")
    ap.add_argument("--out", type=Path, default=None, help="run folder (default runs/<timestamp>)")
    ap.add_argument("--only", nargs="*", default=None, help="notebook names to run (default all)")
    ap.add_argument("--engine", choices=ENGINES, default=None,
                    help="physics engine of the notebooks that simulate (default: each notebook's own, pybullet)")
    args = ap.parse_args(argv)
    run_dir = args.out or Path.cwd() / "runs" / time.strftime("%Y%m%d-%H%M%S")
    if run_dir.exists() and any(run_dir.iterdir()):
        print(f"run folder {run_dir} exists and is not empty; choose a fresh one", file=sys.stderr)
        return 2
    run_dir.mkdir(parents=True, exist_ok=True)
    summaries = {}
    for step in available_steps():
        if args.only and step.notebook not in args.only and Path(step.notebook).stem not in args.only:
            continue
        print(f"== {step.notebook}", flush=True)
        summaries[Path(step.notebook).stem] = s = run_notebook(step, run_dir, quick=args.quick, engine=args.engine)
        print(json.dumps(s, indent=1), flush=True)
        (run_dir / "summary.json").write_text(json.dumps(summaries, indent=1) + "\n")
    print(f"run folder: {run_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
