"""Screening generation bests in perturbed simulators: worker-count independence and the walk's success rule."""
import numpy as np
import pandas as pd
import pytest

from kinboot.learn.evolve import EvolveConfig, evolve, make_executor
from kinboot.sim import ENGINES, SimConfig
from kinboot.transfer.perturbation import perturbed_configs
from kinboot.transfer.screening import screen_run, walk_trial_succeeds

TINY = dict(skill="standup", demo="data/standup_demo.csv", n_control_points=6, population=4, generations=2,
            trial_s=2.0, workers=1, ga={"mutation_prob": 0.3, "mutation_sigma": 0.1})


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("screen") / "run"
    evolve(EvolveConfig(**TINY), run_dir)
    return run_dir


def test_screen_run_same_with_one_and_two_workers(tiny_run):
    one, trials1 = screen_run(tiny_run, n_sims=2, seed=5, return_trials=True)
    with make_executor(2) as ex:
        two, trials2 = screen_run(tiny_run, n_sims=2, seed=5, executor=ex, return_trials=True)
    pd.testing.assert_frame_equal(one, two, check_exact=True)
    pd.testing.assert_frame_equal(trials1, trials2, check_exact=True)
    assert list(one["generation"]) == [0, 1]
    assert one["nominal_reproduced"].all()  # the archived fitness is re-evaluated from the saved config
    assert (one["n_sims"] == 2).all() and one["success_rate"].between(0, 1).all()
    assert "stands_rate" in one and "robust_mean_distance_m" not in one
    assert len(trials1) == 2 * 3 and sorted(trials1["sim"].unique()) == [-1, 0, 1]
    # perturbed simulators change the outcome
    per = trials1[trials1["sim"] >= 0]
    nominal = trials1[trials1["sim"] == -1].set_index("generation")["fitness"]
    assert not np.allclose(per["fitness"], nominal.loc[per["generation"]].to_numpy())
    with pytest.raises(ValueError, match="not recorded"):
        screen_run(tiny_run, n_sims=1, generations=[0, 9])


def test_walk_success_rule():
    assert walk_trial_succeeds(0.30, fell=False, aborted=False, nominal_distance_m=0.5)
    assert not walk_trial_succeeds(0.20, fell=False, aborted=False, nominal_distance_m=0.5)  # < half of nominal
    assert not walk_trial_succeeds(0.60, fell=True, aborted=True, nominal_distance_m=0.5)
    assert not walk_trial_succeeds(-0.01, fell=False, aborted=False, nominal_distance_m=-0.1)  # must go forward
    assert not walk_trial_succeeds(0.04, fell=False, aborted=False, nominal_distance_m=0.05, min_walk_m=0.05)


@pytest.fixture(scope="module")
def tiny_mujoco_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("screen_mj") / "run"
    evolve(EvolveConfig(**{**TINY, "engine": "mujoco"}), run_dir)
    return run_dir


def test_screen_run_centres_on_the_runs_own_engine(tiny_mujoco_run):
    table = screen_run(tiny_mujoco_run, n_sims=1, seed=3)
    # the archived fitness came from MuJoCo: only a MuJoCo nominal simulator reproduces it
    assert table["nominal_reproduced"].all(), table[["generation", "nominal_fitness", "nominal_fitness_sim"]]
    explicit = screen_run(tiny_mujoco_run, n_sims=1, seed=3, base=SimConfig(engine="mujoco"))
    pd.testing.assert_frame_equal(table, explicit, check_exact=True)
    in_pybullet = screen_run(tiny_mujoco_run, n_sims=1, seed=3, base=SimConfig(engine="pybullet"))
    assert not np.allclose(in_pybullet["nominal_fitness_sim"], table["nominal_fitness_sim"])


def test_perturbed_configs_keep_the_engine():
    for engine in ENGINES:
        base = SimConfig(engine=engine)
        for per_joint in (False, True):
            sims = perturbed_configs(base, 3, seed=1, spread={"per_joint": per_joint})
            assert [s.engine for s in sims] == [engine] * 3
            assert all(s.ground_friction != base.ground_friction for s in sims)  # perturbed all the same
