"""``connect(source)``: one place that turns "sim" / "virtual" / "serial" into a robot backend."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from kinboot.core.robotmodel import RobotModel, load_robot
from kinboot.robot.interface import Robot

__all__ = ["SOURCES", "connect"]

SOURCES = ("sim", "virtual", "serial")


def connect(source: str = "sim", *, port: str | None = None, model: RobotModel | str | Path | None = None,
            **options: Any) -> Robot:
    """Open a robot: ``"sim"`` (options: ``config``, ``gui``, ``engine``: "pybullet", the default,
    or "mujoco"), ``"virtual"`` (the real Dynamixel backend on an emulated bus served on a
    pseudo-terminal, stopped when the robot is closed; the emulator is ``robot.virtual_bus``) or
    ``"serial"`` (a real robot on ``port``, e.g. ``/dev/ttyUSB0``). Further options go to the backend
    (``DynamixelRobot``'s ``safe_torque``, ``timeout``, ...). Use it as a context manager, or call
    ``close()``."""
    if source not in SOURCES:
        raise ValueError(f"connect: source must be one of {SOURCES}, got {source!r}")
    robot_model = model if isinstance(model, RobotModel) else load_robot(model)
    if source == "sim":
        from kinboot.sim import make_sim

        return make_sim(robot_model, **options)
    if source == "virtual":
        from kinboot.hardware.virtual_robot import VirtualBusRobot

        return VirtualBusRobot(robot_model, **options)
    if port is None:
        raise ValueError("connect('serial') needs port, e.g. port='/dev/ttyUSB0' (see docs/hardware.md)")
    from kinboot.hardware.dynamixel_robot import DynamixelRobot

    return DynamixelRobot(robot_model, port, **options)
