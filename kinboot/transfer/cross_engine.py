"""Cross-engine transfer: a run evolved in one physics engine replayed in the other.

The paper's Fig. 6 compares each generation's best in the simulator and on the robot. Without a
robot, a second engine stands in for reality: every generation's best of a run evolved in
``pybullet`` is replayed in ``mujoco`` (and the other way round), in the other engine's nominal
simulator and in ``n_sims`` perturbed ones around it
(:func:`kinboot.transfer.screening.screen_run` with ``base=SimConfig(engine=other)``). The
question is the paper's: does the last (fittest) generation transfer, or an earlier one?

:func:`cross_engine_screen` gives one run's table, :func:`transfer_summary` reads it,
:func:`transfer_directions` stacks several runs per direction into one long table and
:func:`direction_summaries` reads every run of it.

Which generation transfers best (:func:`transfer_summary`): the highest success rate in the other
engine's perturbed simulators, ties broken by the higher robust mean fitness there, then the
earlier generation (rule ``"success"`` of :func:`kinboot.transfer.recommend.recommend_generation`
applied to the other engine's columns; ``"robust_mean"`` and ``"threshold"`` likewise).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd

from kinboot.sim import ENGINES, SimConfig
from kinboot.transfer.perturbation import Spread
from kinboot.transfer.recommend import gap_trend, nominal_best_generation, recommend_generation
from kinboot.transfer.runs import load_run_config, recorded_generations
from kinboot.transfer.screening import screen_run

__all__ = ["OTHER_COLUMNS", "cross_engine_screen", "direction_summaries", "other_engine_of",
           "strided_generations", "transfer_directions", "transfer_summary"]

# screen_run's columns kept for the other engine, as other_<name>; its nominal_fitness_sim is other_nominal_fitness
OTHER_COLUMNS = ("nominal_success", "success_rate", "robust_mean_fitness", "robust_std_fitness",
                 "robust_min_fitness", "fell_rate", "n_exploded", "stands_rate", "robust_mean_head_max_m",
                 "nominal_distance_m", "robust_mean_distance_m")


def other_engine_of(engine: str) -> str:
    """The engine that is not ``engine`` (of the two in :data:`kinboot.sim.ENGINES`)."""
    if engine not in ENGINES:
        raise ValueError(f"other_engine_of: engine must be one of {ENGINES}, got {engine!r}")
    others = [e for e in ENGINES if e != engine]
    if len(others) != 1:
        raise ValueError(f"other_engine_of: {len(ENGINES)} engines, name the other one explicitly")
    return others[0]


def strided_generations(run_dir: str | Path, every: int = 1) -> list[int]:
    """Every ``every``-th recorded generation from the first, and always the last one."""
    if int(every) != every or every < 1:
        raise ValueError(f"strided_generations: every must be a positive integer, got {every!r}")
    recorded = recorded_generations(run_dir)
    gens = recorded[:: int(every)]
    return gens if gens[-1] == recorded[-1] else gens + [recorded[-1]]


def cross_engine_screen(run_dir: str | Path, other_engine: str | None = None, n_sims: int = 16, seed: int = 0,
                        generations: Sequence[int] | None = None, executor: Executor | None = None,
                        spread: Spread | Mapping | None = None, walk_fraction: float = 0.5,
                        min_walk_m: float = 0.0, own: pd.DataFrame | None = None,
                        trust_code: bool = False) -> pd.DataFrame:
    """Each generation's best screened in its own engine and in ``other_engine`` (default: the other one).

    Both screenings use ``n_sims`` perturbed simulators drawn with ``seed`` (the same draws, centred
    on each engine's default ``SimConfig``). ``own`` is the run's own-engine screening
    (:func:`~kinboot.transfer.screening.screen_run`) if already made; it is then not recomputed.
    Returns ``own``'s columns plus ``engine`` (the run's), ``other_engine``, ``other_nominal_fitness``
    (the archived best re-evaluated in the other engine's nominal simulator) and ``other_<name>``
    for the :data:`OTHER_COLUMNS` the screening has (success rate, robust fitness, ...).
    """
    cfg = load_run_config(run_dir, trust_code=trust_code)
    other = other_engine or other_engine_of(cfg.engine)
    if other not in ENGINES:
        raise ValueError(f"cross_engine_screen ({run_dir}): other_engine must be one of {ENGINES}, got {other!r}")
    kw: dict[str, Any] = dict(n_sims=n_sims, seed=seed, generations=generations, executor=executor, spread=spread,
                              walk_fraction=walk_fraction, min_walk_m=min_walk_m, trust_code=trust_code)
    if own is None:
        own = cast(pd.DataFrame, screen_run(run_dir, base=SimConfig(engine=cfg.engine), **kw))
    elif generations is not None and sorted(own["generation"]) != sorted(int(g) for g in generations):
        raise ValueError(f"cross_engine_screen: the own-engine table of {run_dir} holds generations "
                         f"{sorted(int(g) for g in own['generation'])}, not the {sorted(generations)} asked for")
    there = cast(pd.DataFrame, screen_run(run_dir, base=SimConfig(engine=other),
                                          **{**kw, "generations": [int(g) for g in own["generation"]]}))
    cols = {"nominal_fitness_sim": "other_nominal_fitness",
            **{c: f"other_{c}" for c in OTHER_COLUMNS if c in there.columns}}
    there = there[["generation", *cols]].rename(columns=cols)
    there.insert(1, "other_engine", other)
    table = own.drop(columns=[c for c in own.columns if c.startswith("other_") or c == "engine"])
    table.insert(1, "engine", cfg.engine)
    return table.merge(there, on="generation", how="left", validate="one_to_one")


def _other_view(table: pd.DataFrame) -> pd.DataFrame:
    """The table with the other engine's success and robust fitness under screen_run's names."""
    need = {"generation", "nominal_fitness", "other_success_rate", "other_robust_mean_fitness"}
    missing = need - set(table.columns)
    if missing:
        raise ValueError(f"transfer_summary: table lacks column(s) {sorted(missing)} (see cross_engine_screen)")
    return pd.DataFrame({"generation": table["generation"], "nominal_fitness": table["nominal_fitness"],
                         "success_rate": table["other_success_rate"],
                         "robust_mean_fitness": table["other_robust_mean_fitness"]})


def _val(row: pd.Series, name: str) -> float | bool | None:
    """A summary value: a success flag as a bool, a number as a float, missing or NaN as None."""
    if name not in row.index:
        return None
    v = row[name]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    x = float(v)
    return x if np.isfinite(x) else None


def transfer_summary(table: pd.DataFrame, rule: str = "success", min_success: float = 0.8) -> dict:
    """Which generation of a :func:`cross_engine_screen` table transfers best to the other engine.

    ``transfer_generation`` is :func:`~kinboot.transfer.recommend.recommend_generation` (``rule``,
    ``min_success``) on the other engine's success rate and robust mean fitness; it is compared with
    the ``last_generation`` and the ``nominal_best_generation`` (the earliest with the highest
    archived fitness: the run's result). For each of the three: its generation and, in the own and in
    the other engine, the perturbed success rate and robust mean fitness, and the nominal success.
    ``earlier_transfers_better``: the transfer generation is earlier than the nominal best and
    succeeds more often in the other engine. ``gap_trend``: Spearman correlation of the generation
    with the archived fitness minus the other engine's robust mean (positive: the gap widens).
    """
    view = _other_view(table)
    picks = {"transfer": recommend_generation(view, rule=rule, min_success=min_success),
             "nominal_best": nominal_best_generation(view), "last": int(table["generation"].max())}
    by = table.set_index("generation")
    out: dict[str, Any] = {"engine": str(by["engine"].iloc[0]) if "engine" in by else None,
                           "other_engine": str(by["other_engine"].iloc[0]) if "other_engine" in by else None,
                           "rule": rule, "n_generations": int(len(table))}
    for name, g in picks.items():
        r = by.loc[g]
        out[f"{name}_generation"] = int(g)
        for col in ("success_rate", "nominal_success", "robust_mean_fitness", "other_success_rate",
                    "other_nominal_success", "other_robust_mean_fitness"):
            out[f"{name}_{col}"] = _val(r, col)
    t, b = by.loc[picks["transfer"]], by.loc[picks["nominal_best"]]
    out["earlier_transfers_better"] = bool(picks["transfer"] < picks["nominal_best"]
                                           and float(t["other_success_rate"]) > float(b["other_success_rate"]))
    trend = gap_trend(view)  # archived fitness against the other engine's robust mean
    out["gap_trend"] = trend if np.isfinite(trend) else None
    out["message"] = _message(out)
    return out


def _pct(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.0%}"


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.4g}"


def _message(s: dict) -> str:
    """The summary in words."""
    where = f"in {s['other_engine']}" if s["other_engine"] else "in the other engine"
    others = (f"the nominal best, generation {s['nominal_best_generation']}, "
              f"{_pct(s['nominal_best_other_success_rate'])}; the last, generation {s['last_generation']}, "
              f"{_pct(s['last_other_success_rate'])}")
    if not s["transfer_other_success_rate"]:
        return (f"no generation succeeds {where}'s perturbed simulators; the highest robust mean fitness there is "
                f"generation {s['transfer_generation']}'s ({_fmt(s['transfer_other_robust_mean_fitness'])}); {others}")
    head = (f"generation {s['transfer_generation']} transfers best ({_pct(s['transfer_other_success_rate'])} success "
            f"{where}); {others}")
    return head + (": an earlier generation transfers better" if s["earlier_transfers_better"] else "")


def transfer_directions(run_dirs_by_engine: Mapping[str, Sequence[str | Path]], n_sims: int = 8, seed: int = 0,
                        every: int = 1, executor: Executor | None = None, spread: Spread | Mapping | None = None,
                        walk_fraction: float = 0.5, min_walk_m: float = 0.0,
                        trust_code: bool = False) -> pd.DataFrame:
    """Several runs per direction in one long table (one row per run and screened generation).

    ``run_dirs_by_engine`` maps the engine the runs were evolved in to their folders (e.g. three
    seeds each); each run is screened with :func:`cross_engine_screen` on every ``every``-th
    generation (and the last). Columns: ``direction`` ("pybullet->mujoco"), ``seed`` (the run's
    evolution seed), ``run_dir`` and the table's columns (``engine``, ``other_engine``, success and
    fitness in both engines).
    """
    parts = []
    for engine, run_dirs in run_dirs_by_engine.items():
        if engine not in ENGINES:
            raise ValueError(f"transfer_directions: engine must be one of {ENGINES}, got {engine!r}")
        for run_dir in run_dirs:
            cfg = load_run_config(run_dir, trust_code=trust_code)
            if cfg.engine != engine:
                raise ValueError(f"transfer_directions: {run_dir} was evolved in {cfg.engine}, listed under {engine}")
            t = cross_engine_screen(run_dir, n_sims=n_sims, seed=seed,
                                    generations=strided_generations(run_dir, every), executor=executor,
                                    spread=spread, walk_fraction=walk_fraction, min_walk_m=min_walk_m,
                                    trust_code=trust_code)
            t.insert(0, "direction", f"{engine}->{t['other_engine'].iloc[0]}")
            t.insert(1, "seed", int(cfg.seed))
            t.insert(2, "run_dir", str(run_dir))
            parts.append(t)
    if not parts:
        raise ValueError("transfer_directions: no run folder given")
    return pd.concat(parts, ignore_index=True)


def direction_summaries(long: pd.DataFrame, rule: str = "success", min_success: float = 0.8) -> pd.DataFrame:
    """:func:`transfer_summary` of every run of a :func:`transfer_directions` table, one row each
    (``direction``, ``seed``, ``run_dir`` and the summary's values but its message)."""
    rows = []
    for (direction, seed, run_dir), t in long.groupby(["direction", "seed", "run_dir"], sort=True):
        s = transfer_summary(t.sort_values("generation"), rule=rule, min_success=min_success)
        s.pop("message")
        rows.append({"direction": direction, "seed": seed, "run_dir": run_dir, **s})
    return pd.DataFrame(rows)
