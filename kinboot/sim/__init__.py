"""The simulated robot: one interface (:mod:`.simulated`) over two engines, pybullet
(:mod:`.pybullet_robot`, the default) and MuJoCo (:mod:`.mujoco_robot`), chosen by
``SimConfig.engine`` through :func:`make_sim`; the AX-12A servo model (:mod:`.servo`), rendering."""
from kinboot.sim.config import ENGINES, SimConfig
from kinboot.sim.engines import make_sim
from kinboot.sim.pybullet_robot import SimRobot
from kinboot.sim.servo import AX12Bank, ServoParams
from kinboot.sim.simulated import SimulatedRobot, SimulationExploded

__all__ = ["ENGINES", "AX12Bank", "ServoParams", "SimConfig", "SimRobot", "SimulatedRobot", "SimulationExploded",
           "make_sim"]
