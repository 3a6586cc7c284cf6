"""The benchmark report's vocabulary: statistics of repeated measurements, headline figures, targets.

Every figure is a :func:`summarize` of its repeats (median with quartiles, IQR, min, max, samples);
the headline keys of the report are the medians, with ``<key>_spread`` = the IQR beside them
(:func:`set_headline`); :func:`check_targets` flags each target as passed, missed or not measured.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

__all__ = ["FORMAT", "HEADLINE_KEYS", "SPREAD_NOTE", "TARGETS", "Target", "check_targets", "round_report",
           "set_headline", "summarize"]

FORMAT = "kinboot-benchmark/1"
HEADLINE_KEYS = ("eval_ratio", "sim_s_per_wall_s", "scaling_2_workers", "ga_overhead_share", "posture_18k_s",
                 "posture_18k_peak_gib", "recorder_p99_ms", "eval_ratio_pybullet", "eval_ratio_mujoco",
                 "sim_s_per_wall_s_mujoco", "engine_speedup", "scaling_2_workers_pybullet", "scaling_2_workers_mujoco",
                 "workers_busy_pybullet", "workers_busy_mujoco", "standup_mujoco_s", "standup_mujoco_max_s")


class Target(NamedTuple):
    """A target on report key ``key``: ``value op threshold`` (and report key ``also`` true, if given)."""

    key: str
    op: str  # ">=", "<" or "<="
    threshold: float
    what: str
    also: str | None = None


_OPS: dict[str, Callable[[float, float], bool]] = {">=": lambda v, t: v >= t, "<": lambda v, t: v < t,
                                                   "<=": lambda v, t: v <= t}

TARGETS = {
    "eval_ratio": Target("eval_ratio", ">=", 0.95, "evaluation overhead at most 5 % over the bare pybullet loop"),
    "scaling_2_workers": Target("scaling_2_workers", ">=", 1.8, "2 workers at least 1.8 x as fast as 1"),
    "ga_overhead_share": Target("ga_overhead_share", "<", 0.01, "GA overhead under 1 % of a generation"),
    "posture_18k_s": Target("posture_18k_s", "<", 60.0, "posture comparison on 18,000 frames under 60 s"),
    "posture_18k_peak_gib": Target("posture_18k_peak_gib", "<", 2.0, "... and under 2 GiB"),
    "recorder_p99_ms": Target("recorder_p99_ms", "<", 2.0, "recorder p99 period error under 2 ms at 20 Hz"),
    "eval_ratio_pybullet": Target("eval_ratio_pybullet", ">=", 0.95,
                                  "evaluation overhead at most 5 % over the bare pybullet loop (= eval_ratio)"),
    "eval_ratio_mujoco": Target("eval_ratio_mujoco", ">=", 0.95,
                                "evaluation overhead at most 5 % over the bare MuJoCo loop"),
    "engine_speedup": Target("engine_speedup", ">=", 8.0,
                             "MuJoCo at least 8 x pybullet's stand-up evaluations per CPU second"),
    "scaling_2_workers_pybullet": Target("scaling_2_workers_pybullet", ">=", 1.8,
                                         "pybullet: 2 workers at least 1.8 x as fast as 1 (= scaling_2_workers)"),
    "scaling_2_workers_mujoco": Target("scaling_2_workers_mujoco", ">=", 1.8,
                                       "MuJoCo: 2 workers at least 1.8 x as fast as 1"),
    "standup_mujoco": Target("standup_mujoco_max_s", "<=", 180.0,
                             "notebook 03 in MuJoCo: every seed within 180 s, and its final best stands",
                             also="standup_mujoco_all_stand"),
}

SPREAD_NOTE = ("<key>_spread is the inter-quartile range of the repeats (recorder: of the p99 over "
               "consecutive windows; standup_mujoco_s: over the seeds); details hold quartiles, min, max and samples")


def summarize(samples: Sequence[float] | np.ndarray) -> dict[str, Any]:
    """Median, quartiles, IQR, min, max, n and the samples of a list of measurements."""
    x = np.asarray([float(s) for s in samples], dtype=float)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"summarize: need finite samples, got {list(x)}")
    q25, med, q75 = np.percentile(x, [25, 50, 75])
    return {"median": float(med), "q25": float(q25), "q75": float(q75), "iqr": float(q75 - q25),
            "min": float(x.min()), "max": float(x.max()), "n": int(x.size),
            "samples": [float(v) for v in x]}


def round_report(o: Any, digits: int = 6) -> Any:
    """``o`` with every float rounded to ``digits`` (non-finite ones become None), numpy scalars made plain."""
    if isinstance(o, float):
        return round(o, digits) if math.isfinite(o) else None
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return round_report(o.item(), digits)
    if isinstance(o, dict):
        return {str(k): round_report(v, digits) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [round_report(v, digits) for v in o]
    return o


def set_headline(report: dict[str, Any], key: str, stats: dict[str, Any] | None, value: float | None = None) -> None:
    """``report[key]`` = the median of ``stats`` and ``report[key_spread]`` = its IQR (or ``value``, spread 0)."""
    if stats is not None:
        report[key] = stats["median"]
        report[f"{key}_spread"] = stats["iqr"]
    else:
        report[key] = value
        report[f"{key}_spread"] = 0.0


def check_targets(report: dict[str, Any]) -> dict[str, Any]:
    """Each target of :data:`TARGETS` with its value, threshold and pass flag (None: not measured)."""
    out = {}
    for name, t in TARGETS.items():
        v = report.get(t.key)
        also = None if t.also is None else report.get(t.also)
        if v is None or (t.also is not None and also is None):
            ok = None
        else:
            ok = bool(_OPS[t.op](v, t.threshold)) and (t.also is None or bool(also))
        target = f"{t.op} {t.threshold:g}" + ("" if t.also is None else f" and {t.also}")
        entry = {"value": v, "target": target, "pass": ok, "what": t.what}
        if t.also is not None:
            entry[t.also] = also
        out[name] = entry
    return out
