"""``mujoco``, imported with off-screen rendering on EGL unless the user chose otherwise (``MUJOCO_GL``)."""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402  (MUJOCO_GL must be set first)

__all__ = ["mujoco"]
