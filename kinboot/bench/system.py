"""What the machine is and how busy it is: machine information, load sampling and CPU accounting from ``/proc``.

The benchmark runs on shared machines, so beside every timing it records the load average, the CPU
seconds this process tree used (:func:`process_tree_cpu_s`) and the CPU the whole machine was busy
with (:func:`machine_cpu_busy`). Linux ``/proc`` is read directly; elsewhere the figures are None.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import importlib.metadata
import math
import os
import platform
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

__all__ = ["LoadMonitor", "cpu_times", "log", "machine_cpu_busy", "machine_info", "process_tree_cpu_s", "timed"]

_T = TypeVar("_T")


def log(msg: str) -> None:
    """One progress line on standard error (the report itself goes to standard output)."""
    print(f"[benchmark {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def timed(fn: Callable[[], _T]) -> tuple[float, _T]:
    """(wall seconds, result) of calling ``fn``."""
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def _version(pkg: str) -> str | None:
    try:
        return importlib.metadata.version(pkg)
    except importlib.metadata.PackageNotFoundError:
        return None


def machine_info() -> dict[str, Any]:
    """CPU model, cores, Python / pybullet / MuJoCo / numpy versions, platform and date."""
    cpu = platform.processor() or "unknown"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return {
        "cpu_model": cpu,
        "cores": os.cpu_count(),
        "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "python": platform.python_version(),
        "pybullet": _version("pybullet"),
        "mujoco": _version("mujoco"),
        "papermill": _version("papermill"),
        "numpy": _version("numpy"),
        "dask": _version("distributed"),
        "platform": platform.platform(),
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


def cpu_times() -> tuple[float, float] | None:
    """(total, idle) clock ticks of the whole machine so far, from the first line of ``/proc/stat``."""
    try:
        parts = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except (OSError, IndexError):
        return None
    v = [float(p) for p in parts]
    idle = v[3] + (v[4] if len(v) > 4 else 0.0)
    return sum(v[:8]), idle


class LoadMonitor:
    """Samples the 1-minute load average and whole-machine CPU busy share (``/proc/stat``)."""

    def __init__(self, every_s: float = 5.0):
        self.every_s = every_s
        self.samples: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="kinboot-bench-load", daemon=True)
        self._cpu0: tuple[float, float] | None = None
        self._cpu1: tuple[float, float] | None = None

    def _run(self) -> None:
        while not self._stop.is_set():
            self.samples.append((time.time(), os.getloadavg()[0]))
            self._stop.wait(self.every_s)

    def __enter__(self) -> LoadMonitor:
        self._t0, self._cpu0 = time.time(), cpu_times()
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self._t1, self._cpu1 = time.time(), cpu_times()

    def window(self, t0: float, t1: float) -> dict[str, float]:
        """Minimum, maximum and mean load average sampled between wall times ``t0`` and ``t1``."""
        vals = [v for t, v in self.samples if t0 <= t <= t1] or [os.getloadavg()[0]]
        return {"load1_min": min(vals), "load1_max": max(vals), "load1_mean": float(np.mean(vals))}

    def overall(self) -> dict[str, Any]:
        """The load over the whole run and the share of the machine's CPU time that was busy."""
        out: dict[str, Any] = {"load1_samples": len(self.samples), **self.window(-math.inf, math.inf)}
        if self._cpu0 and self._cpu1:
            total, idle = self._cpu1[0] - self._cpu0[0], self._cpu1[1] - self._cpu0[1]
            out["cpu_busy_share"] = (total - idle) / total if total > 0 else None
        return out


def _clock_tick() -> int:
    return os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def process_tree_cpu_s(root: int | None = None) -> float | None:
    """CPU seconds (user + system) used so far by process ``root`` (default: this one) and all its
    live descendants, from ``/proc`` (Linux); None elsewhere. Worker processes count while alive."""
    root = os.getpid() if root is None else root
    tick = _clock_tick()
    stats: dict[int, tuple[int, float]] = {}
    try:
        entries = [e for e in os.listdir("/proc") if e.isdigit()]
    except OSError:
        return None
    for e in entries:
        try:
            raw = Path(f"/proc/{e}/stat").read_text()
        except OSError:
            continue  # gone meanwhile
        fields = raw[raw.rindex(")") + 2:].split()  # after "pid (comm) "
        stats[int(e)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / tick)
    if root not in stats:
        return None
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in stats.items():
        children.setdefault(ppid, []).append(pid)
    total, todo = 0.0, [root]
    while todo:
        pid = todo.pop()
        total += stats[pid][1]
        todo.extend(children.get(pid, []))
    return total


def machine_cpu_busy() -> tuple[float, float] | None:
    """(total, idle) CPU seconds of the whole machine so far, from ``/proc/stat``."""
    t = cpu_times()
    if t is None:
        return None
    tick = _clock_tick()
    return t[0] / tick, t[1] / tick
