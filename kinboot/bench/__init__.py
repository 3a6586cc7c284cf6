"""Benchmarks that print figures: ``python -m kinboot.bench`` (see :mod:`.benchmark`).

:mod:`.benchmark` runs the sections (:mod:`.evaluation` against :mod:`.bare_loop`, :mod:`.eval_mujoco`
against :mod:`.bare_mujoco`, :mod:`.engines`, :mod:`.generations` with :mod:`.worker_busy`,
:mod:`.ga_overhead`, :mod:`.posture_session`, :mod:`.recorder`, :mod:`.standup_mujoco`) under
:class:`.settings.BenchSettings`, with machine and load figures from :mod:`.system` and the report's
statistics and targets from :mod:`.report`; :mod:`.posture` is the standalone posture-model scale benchmark.
"""

__all__: list[str] = []
