"""pybullet and MuJoCo simulate the same robot alike: servo step responses, standing, a drop, and motions.

The servo step responses are the calibration plan (every servo, three amplitudes up and down, torso held in the
air); a physics step (1/240 s) is 5 % of the shortest move, so the gravity-free comparison allows
a few of the 20 deg moves one step beyond 10 %. ROBOTIS' factory motions are played when the user's
file is named by ``KINBOOT_FACTORY_MTN`` (it is not the project's to ship); the project's own motion
file (the demonstrations as pages) always is.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from kinboot.core.rollout import quat_tilt
from kinboot.data.demo_io import load_demonstration
from kinboot.paths import data_dir
from kinboot.sim import ENGINES, SimConfig, make_sim
from kinboot.sim.servo import ServoParams
from kinboot.transfer import calibration as C
from kinboot.transfer import roboplus


def _relative_gaps(model, gravity: float) -> np.ndarray:
    plan = C.make_plan(model, model.joint_names)
    t = {e: C.simulate_plan(ServoParams(), plan, model, gravity=gravity, engine=e).set_index("move") for e in ENGINES}
    a = t["pybullet"]["reach_time"].to_numpy()
    b = t["mujoco"]["reach_time"].reindex(t["pybullet"].index).to_numpy()
    assert np.isfinite(a).all() and np.isfinite(b).all()  # every move arrives in both engines
    assert len(a) == 6 * model.n_joints  # three amplitudes, up and down
    return np.abs(b - a) / a


def test_servo_step_responses_agree_hanging_under_gravity(model):
    gap = _relative_gaps(model, 9.81)
    assert gap.max() <= 0.10, np.round(gap, 3)


def test_servo_step_responses_agree_without_gravity(model):
    gap = _relative_gaps(model, 0.0)
    assert np.median(gap) < 0.05
    assert (gap <= 0.10).mean() >= 0.9 and gap.max() <= 0.12, np.round(np.sort(gap)[-6:], 3)


def _stand_and_drop(engine: str) -> dict[str, float]:
    with make_sim(config=SimConfig(engine=engine)) as s:
        s.reset()
        s.wait_until(2.0)
        p0, _ = s.base_pose()
        s.wait_until(12.0)
        p1, quat = s.base_pose()
        out = {"drift_m": float(np.linalg.norm(p1 - p0)), "lean_deg": float(np.degrees(quat_tilt(quat))),
               "head": float(s.head_position()[2] / s.standing_head_z), "standing_head_z": s.standing_head_z}
        s.reset()
        pos, quat = s.base_pose()
        s.place(None, pos + np.array([0, 0, 0.05]), quat)
        s.wait_until(3.0)
        out["drop_head"] = float(s.head_position()[2] / s.standing_head_z)
        out["drop_feet"] = float(all(s.ground_contacts()[1]))
    return out


def test_standing_and_a_5cm_drop_agree():
    pb, mj = (_stand_and_drop(e) for e in ENGINES)
    for r in (pb, mj):
        assert r["drift_m"] < 0.01 and r["lean_deg"] < 8.0 and r["head"] > 0.95
        assert r["drop_head"] > 0.95 and r["drop_feet"] == 1.0
    assert abs(pb["standing_head_z"] - mj["standing_head_z"]) < 0.002  # the same body, placed alike
    assert abs(pb["head"] - mj["head"]) < 0.01 and abs(pb["drop_head"] - mj["drop_head"]) < 0.01


def _chains(mtn: Path, chains: list, model) -> dict[str, list[roboplus.ChainResult]]:
    motion = roboplus.load_motion(mtn)
    out = {}
    for e in ENGINES:
        with make_sim(model, engine=e) as sim:
            out[e] = [roboplus.play_chain(sim, motion, c, start=start, max_chain_s=10.0) for c, start in chains]
    return out


def test_the_projects_own_motion_file_behaves_alike(model, tmp_path):
    demos = [(n, load_demonstration(data_dir() / f, model=model)) for n, f in
             (("standup demo", "standup_demo.csv"), ("walk demo", "walk_demo.csv"))]
    path, first = roboplus.demo_motion_file([(n, d.times, d.q) for n, d in demos], model, tmp_path / "demos.mtn")
    res = _chains(path, [(first["standup demo"], "lying_back"), (first["walk demo"], "standing")], model)
    for (pb, mj) in zip(res["pybullet"], res["mujoco"]):
        assert pb.ends_standing == mj.ends_standing and pb.fell == mj.fell
    assert not res["pybullet"][0].ends_standing  # the demonstration replayed without the teacher does not stand


@pytest.mark.skipif(not os.environ.get("KINBOOT_FACTORY_MTN"), reason="set KINBOOT_FACTORY_MTN to ROBOTIS' Type A .mtn")
def test_factory_getups_and_walk_behave_alike(model):
    chains = [(27, "lying_front"), (28, "lying_back"), ([31, 32], "standing")]  # F getup, B getup, walk
    res = _chains(Path(os.environ["KINBOOT_FACTORY_MTN"]), chains, model)
    for e in ENGINES:
        assert all(r.ends_standing for r in res[e]), e
    walk = [res[e][2].distance_m for e in ENGINES]
    assert min(walk) > 0.5 and abs(walk[0] - walk[1]) < 0.15 * max(walk), walk
