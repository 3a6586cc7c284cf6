"""How busy the workers of an executor were during a generation: :class:`TimedExecutor`.

It stands in for an executor in kinboot's own code path (``PopulationEvaluator`` ->
``workers.map_tasks`` -> ``executor.map``): every task runs inside the worker wrapped by
:class:`TimedCall`, which returns the task's result with the worker's process id, the task's start
and end (wall clock, shared by all processes) and its wall and CPU seconds; the proxy hands the
plain results back and keeps the timings. :func:`busy_summary` turns one generation's timings
into busy shares, so a worker left idle at the end (a straggler on the other) shows.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, Future
from typing import Any

import numpy as np

__all__ = ["TaskTiming", "TimedCall", "TimedExecutor", "busy_summary"]

TaskTiming = tuple[int, float, float, float, float]  # (pid, start, end (time.time), wall s, CPU s of the thread)


class TimedCall:
    """``fn`` with its timing inside the process that runs it (picklable when ``fn`` is)."""

    def __init__(self, fn: Callable[..., Any]):
        self.fn = fn

    def __call__(self, *args: Any) -> tuple[Any, TaskTiming]:
        t0w, t0, c0 = time.time(), time.perf_counter(), time.thread_time()
        out = self.fn(*args)
        return out, (os.getpid(), t0w, time.time(), time.perf_counter() - t0, time.thread_time() - c0)


class TimedExecutor(Executor):
    """An executor's ``map`` with each task timed in its worker (:attr:`timings`, cleared by :meth:`clear`)."""

    def __init__(self, inner: Executor):
        self.inner = inner
        self.timings: list[TaskTiming] = []

    def clear(self) -> None:
        """Forget the recorded timings."""
        self.timings = []

    def map(self, fn: Callable[..., Any], *iterables: Iterable[Any], timeout: float | None = None,
            chunksize: int = 1, **kw: Any) -> Iterator[Any]:
        """The inner executor's map of ``fn``, each call timed in its worker; results as plain ``fn`` gives."""
        out = []
        for res, timing in self.inner.map(TimedCall(fn), *iterables, timeout=timeout, chunksize=chunksize, **kw):
            self.timings.append(timing)
            out.append(res)
        return iter(out)

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        """The inner executor's submit (not timed)."""
        return self.inner.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Nothing: the inner executor belongs to whoever made it."""


def busy_summary(timings: list[TaskTiming], workers: int, start: float, end: float) -> dict[str, Any]:
    """Busy shares of one generation from ``start`` to ``end`` (wall clock): the tasks' wall and CPU
    seconds over ``workers`` x the generation's wall time, per worker process, and the idle tail (the
    longest a worker sat idle from its last task's end to the generation's end; a worker that ran no
    task idled the whole generation)."""
    span = max(end - start, 1e-12)
    by_pid: dict[int, list[TaskTiming]] = {}
    for t in timings:
        by_pid.setdefault(t[0], []).append(t)
    per_worker = [{"tasks": len(ts), "busy_share": float(sum(t[3] for t in ts) / span),
                   "idle_tail_s": float(max(0.0, end - max(t[2] for t in ts)))} for ts in by_pid.values()]
    tails = [w["idle_tail_s"] for w in per_worker] + [span] * max(0, workers - len(by_pid))
    return {
        "busy_share": float(sum(t[3] for t in timings) / (workers * span)),
        "busy_cpu_share": float(sum(t[4] for t in timings) / (workers * span)),
        "idle_tail_s": float(max(tails)) if tails else span,
        "workers_seen": len(by_pid),
        "tasks": len(timings),
        "per_worker": sorted(per_worker, key=lambda w: -w["tasks"]),
        "task_s": float(np.median([t[3] for t in timings])) if timings else None,
    }
