"""The ``standup_mujoco`` section: notebook 03 at its defaults in MuJoCo, seed by seed, with papermill.

Each seed runs ``notebooks/03_evolve_standup.ipynb`` headless as the main job does
(:func:`kinboot.mainjob.run_notebook`: papermill, the ``python3`` kernel, working directory = the
notebooks folder, so its relative paths work) with
``engine="mujoco"``, the seed and a temporary ``out_dir``. Per seed: the wall time of the whole
notebook, the first generation whose best stands (``generations/gen_NNNN.json`` metadata
``stands``) and the evolution's wall time when it was reached (``history.csv`` ``wall_time``: the
time to the first standing motion), and whether the final best stands (``summary.json``
``best_stands``, ``best_stands_held_5s``). :func:`notebook_parameters` and :func:`standup_config`
give the notebook's defaults to the other sections too (their generation-0 population).
"""
from __future__ import annotations

import ast
import dataclasses
import json
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kinboot.bench.report import summarize
from kinboot.bench.settings import BenchSettings
from kinboot.bench.system import log

if TYPE_CHECKING:
    from kinboot.learn.config import EvolveConfig

__all__ = ["NOTEBOOK", "bench_standup_mujoco", "notebook_parameters", "run_seed", "standup_config"]

NOTEBOOK = "03_evolve_standup.ipynb"


def notebook_parameters(notebook: str = NOTEBOOK) -> dict[str, Any]:
    """The literal assignments of a notebook's cell tagged ``parameters`` (its defaults)."""
    from kinboot.paths import notebooks_dir

    path = notebooks_dir() / notebook
    nb = json.loads(path.read_text(encoding="utf-8"))
    for i, cell in enumerate(nb.get("cells", [])):
        if cell.get("cell_type") != "code" or "parameters" not in cell.get("metadata", {}).get("tags", []):
            continue
        src = cell["source"] if isinstance(cell["source"], str) else "".join(cell["source"])
        out = {}
        for node in ast.parse(src).body:
            if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
                try:
                    out[node.targets[0].id] = ast.literal_eval(node.value)
                except ValueError:
                    raise ValueError(f"{path}: cell {i}, line {node.lineno}: parameter {node.targets[0].id} "
                                     "is not a literal") from None
        return out
    raise ValueError(f"{path}: no code cell tagged 'parameters'")


def standup_config(**overrides: Any) -> EvolveConfig:
    """The :class:`~kinboot.learn.config.EvolveConfig` notebook 03 builds at its defaults (its
    parameters that are config fields; the demonstration path taken from the notebooks folder),
    with ``overrides`` applied."""
    from kinboot.learn.config import EvolveConfig
    from kinboot.paths import notebooks_dir, portable_path

    p = notebook_parameters(NOTEBOOK)
    names = {f.name for f in dataclasses.fields(EvolveConfig)}
    fields: dict[str, Any] = {k: v for k, v in p.items() if k in names}
    if isinstance(fields.get("demo"), str):
        fields["demo"] = portable_path(notebooks_dir() / fields["demo"])
    fields["skill"] = "standup"
    fields.update(overrides)
    return EvolveConfig(**fields)


def _first_standing(run_dir: Path) -> tuple[int | None, float | None]:
    """The first generation whose best stands and the history's wall time at it (None, None: never)."""
    from kinboot.learn.archive import RunArchive

    archive = RunArchive(run_dir)
    history = archive.load_history()
    for g in archive.generations():
        if archive.load_best(g).get("metadata", {}).get("stands"):
            rows = history[history["generation"] == g]
            return g, (float(rows["wall_time"].iloc[0]) if len(rows) else None)
    return None, None


def run_seed(seed: int, params: dict[str, Any], out_dir: Path) -> dict[str, Any]:
    """Execute notebook 03 in MuJoCo for ``seed`` (as the main job runs a notebook, into
    ``out_dir/03_evolve_standup``); its wall time and outcome."""
    from kinboot.mainjob import Step, run_notebook

    t0 = time.perf_counter()
    summary = run_notebook(Step(NOTEBOOK, params={**params, "seed": int(seed)}, engine=True), out_dir,
                           engine="mujoco")  # into out_dir/<notebook name>/
    wall = time.perf_counter() - t0
    gen, gen_wall = _first_standing(Path(summary["run_dir"]))
    return {
        "seed": int(seed), "wall_s": wall, "notebook_wall_s": summary.get("wall_s"),
        "first_stand_generation": gen, "first_stand_wall_s": gen_wall,
        "best_stands": bool(summary["best_stands"]), "best_stands_held_5s": bool(summary["best_stands_held_5s"]),
        "best_fitness": summary.get("best_fitness"), "best_generation": summary.get("best_generation"),
        "generations_run": summary.get("generations_run"), "evaluations": summary.get("evaluations"),
    }


def bench_standup_mujoco(s: BenchSettings) -> dict[str, Any]:
    """Notebook 03 in MuJoCo for each of ``s.standup_seeds``, one after another (a failed seed is
    reported with its error; the others still are)."""
    params = dict(s.standup_params)
    rows: list[dict[str, Any]] = []
    errors: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="kinboot-bench-standup-") as tmp:
        for seed in s.standup_seeds:
            log(f"standup_mujoco: notebook 03, engine mujoco, seed {seed}")
            try:
                row = run_seed(seed, params, Path(tmp) / f"seed_{seed}")
            except Exception as e:
                errors[str(seed)] = f"{type(e).__name__}: {str(e)[-2000:]}"
                log(f"standup_mujoco: seed {seed} FAILED: {errors[str(seed)][:300]}")
                continue
            log(f"standup_mujoco: seed {seed}: {row['wall_s']:.1f} s, first stands in generation "
                f"{row['first_stand_generation']}, final best stands: {row['best_stands']}")
            rows.append(row)
    if not rows:
        raise RuntimeError(f"standup_mujoco: every seed failed: {errors}")
    walls = [r["wall_s"] for r in rows]
    return {
        "standup_mujoco_s": summarize(walls),
        "standup_mujoco_max_s": float(max(walls)),
        "all_stand": bool(not errors and all(r["best_stands"] for r in rows)),
        "all_stand_held_5s": bool(not errors and all(r["best_stands_held_5s"] for r in rows)),
        "seeds": rows,
        "errors": errors,
        "parameters": {**params, "engine": "mujoco"},
        "notebook": f"notebooks/{NOTEBOOK} at its defaults but for the parameters given",
    }
