"""Choosing the generation to try on the hardware from a screening table, and whether the nominal
best exploits the nominal simulator."""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["RULES", "exploitation_summary", "gap_trend", "nominal_best_generation", "recommend_generation"]

RULES = ("success", "robust_mean", "threshold")


def _num(v: Any) -> float:
    """A table value as a float that ranks NaN lowest."""
    x = float(v)
    return -math.inf if math.isnan(x) else x


def recommend_generation(table: pd.DataFrame, rule: str = "success", min_success: float = 0.8) -> int:
    """The generation to try on the hardware.

    * ``"success"`` (default): highest ``success_rate``; ties broken by the higher
      ``robust_mean_fitness``, then the earlier generation.
    * ``"robust_mean"``: highest ``robust_mean_fitness``; ties by ``success_rate``, then earlier.
    * ``"threshold"``: among generations with ``success_rate >= min_success`` the highest
      ``robust_mean_fitness`` (ties: earlier), like the paper's "fittest individual that still
      transfers"; if none qualifies, the ``"success"`` rule. For a walk this avoids a trivially
      safe, barely moving early generation.

    NaN values rank lowest.
    """
    if rule not in RULES:
        raise ValueError(f"recommend_generation: rule must be one of {RULES}, got {rule!r}")
    need = {"generation", "success_rate", "robust_mean_fitness"}
    missing = need - set(table.columns)
    if missing:
        raise ValueError(f"recommend_generation: table lacks column(s) {sorted(missing)}")
    if len(table) == 0:
        raise ValueError("recommend_generation: empty table")
    rows = [(int(r.generation), _num(r.success_rate), _num(r.robust_mean_fitness)) for r in table.itertuples()]
    if rule == "threshold":
        ok = [r for r in rows if r[1] >= min_success]
        if ok:
            return min(ok, key=lambda r: (-r[2], r[0]))[0]
        rule = "success"
    if rule == "success":
        return min(rows, key=lambda r: (-r[1], -r[2], r[0]))[0]
    return min(rows, key=lambda r: (-r[2], -r[1], r[0]))[0]


def nominal_best_generation(table: pd.DataFrame) -> int:
    """The generation whose best has the highest archived nominal fitness (ties: the earliest)."""
    rows = [(int(r.generation), _num(r.nominal_fitness)) for r in table.itertuples()]
    return min(rows, key=lambda r: (-r[1], r[0]))[0]


def exploitation_summary(table: pd.DataFrame, rule: str = "success", min_success: float = 0.8) -> dict:
    """Does the nominal-best generation exploit the nominal simulator?

    Compares the generation with the highest nominal fitness with the recommended one:
    ``nominal_best_less_robust`` is True when the nominal best has a lower success rate, or the
    same rate and a lower robust mean fitness. ``exploits_nominal`` additionally needs the nominal
    best to come later than the recommended generation (fitter in the simulator, worse off it).
    ``late_exploiting_generations`` lists the generations after the recommended one that beat it
    nominally but not robustly. ``gap_trend`` is the Spearman correlation of the generation with
    the nominal-minus-robust fitness gap (positive: the gap widens as evolution goes on; NaN for
    fewer than 3 generations).
    """
    rec = recommend_generation(table, rule=rule, min_success=min_success)
    nb = nominal_best_generation(table)
    by = table.set_index("generation")
    r, b = by.loc[rec], by.loc[nb]
    less = bool(_num(b.success_rate) < _num(r.success_rate)
                or (_num(b.success_rate) == _num(r.success_rate)
                    and _num(b.robust_mean_fitness) < _num(r.robust_mean_fitness)))
    late = [int(g) for g, x in by.iterrows()
            if g > rec and _num(x.nominal_fitness) > _num(r.nominal_fitness)
            and (_num(x.success_rate) < _num(r.success_rate)
                 or _num(x.robust_mean_fitness) < _num(r.robust_mean_fitness))]
    trend = gap_trend(table)
    exploits = less and nb > rec
    msg = _message(rec, nb, r, b, exploits)
    return {
        "rule": rule,
        "recommended_generation": int(rec),
        "nominal_best_generation": int(nb),
        "recommended_success_rate": _json_float(r.success_rate),
        "nominal_best_success_rate": _json_float(b.success_rate),
        "recommended_robust_mean_fitness": _json_float(r.robust_mean_fitness),
        "nominal_best_robust_mean_fitness": _json_float(b.robust_mean_fitness),
        "recommended_nominal_fitness": _json_float(r.nominal_fitness),
        "nominal_best_nominal_fitness": _json_float(b.nominal_fitness),
        "nominal_best_less_robust": less,
        "exploits_nominal": bool(exploits),
        "late_exploiting_generations": late,
        "gap_trend": _json_float(trend),
        "message": msg,
    }


def gap_trend(table: pd.DataFrame) -> float:
    """Spearman correlation of the generation with the nominal-minus-robust fitness gap (NaN for
    fewer than 3 generations, a non-finite or a constant gap)."""
    trend = float("nan")
    if len(table) >= 3:
        from scipy.stats import spearmanr

        nominal = table.get("nominal_fitness_sim", table["nominal_fitness"])
        gap = (nominal - table["robust_mean_fitness"]).to_numpy(dtype=float)
        if np.all(np.isfinite(gap)) and np.ptp(gap) > 0:
            trend = float(spearmanr(table["generation"], gap)[0])
    return trend


def _message(rec: int, nb: int, r: pd.Series, b: pd.Series, exploits: bool) -> str:
    """The summary in words: recommended generation ``rec`` (row ``r``) against the nominal best ``nb`` (``b``)."""
    if nb == rec:
        return f"generation {rec} is both the nominal best and the most robust: no sign of exploiting the simulator"
    if exploits:
        return (f"the nominal best (generation {nb}: success {_num(b.success_rate):.0%}, robust mean fitness "
                f"{_num(b.robust_mean_fitness):.4g}) is less robust than generation {rec} (success "
                f"{_num(r.success_rate):.0%}, robust mean fitness {_num(r.robust_mean_fitness):.4g}): later "
                f"generations exploit the nominal simulator")
    return (f"recommended generation {rec} (success {_num(r.success_rate):.0%}) differs from the nominal best "
            f"{nb} (success {_num(b.success_rate):.0%})")


def _json_float(v: Any) -> float | None:
    x = float(v)
    return x if math.isfinite(x) else None
