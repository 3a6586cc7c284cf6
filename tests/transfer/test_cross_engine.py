"""Cross-engine transfer: a tiny run of each engine replayed in the other, the long table of both
directions, its reading and its figure."""
import json

import numpy as np
import pandas as pd
import pytest

from kinboot.learn.evolve import EvolveConfig, evolve
from kinboot.sim import SimConfig
from kinboot.transfer.cross_engine import (
    cross_engine_screen,
    direction_summaries,
    other_engine_of,
    strided_generations,
    transfer_directions,
    transfer_summary,
)
from kinboot.transfer.screening import screen_run
from kinboot.ui.screening_plots import plot_cross_engine


@pytest.fixture(scope="module")
def runs(tmp_path_factory, tiny_standup):
    """One tiny run per engine: {engine: run folder}."""
    out = {}
    for engine in ("pybullet", "mujoco"):
        out[engine] = tmp_path_factory.mktemp(f"xe_{engine}") / "run"
        evolve(EvolveConfig(**{**tiny_standup, "engine": engine, "seed": 1}), out[engine])
    return out


def test_other_engine_and_strides(runs):
    assert other_engine_of("pybullet") == "mujoco" and other_engine_of("mujoco") == "pybullet"
    with pytest.raises(ValueError, match="engine must be one of"):
        other_engine_of("ode")
    assert strided_generations(runs["mujoco"], 2) == [0, 2]
    assert strided_generations(runs["mujoco"], 5) == [0, 2]  # the last generation always
    assert strided_generations(runs["mujoco"]) == [0, 1, 2]
    with pytest.raises(ValueError, match="positive integer"):
        strided_generations(runs["mujoco"], 0)


def test_cross_engine_screen_is_both_screenings(runs):
    run = runs["mujoco"]
    table = cross_engine_screen(run, n_sims=1, seed=2, generations=[0, 2])
    own = screen_run(run, n_sims=1, seed=2, generations=[0, 2])
    there = screen_run(run, n_sims=1, seed=2, generations=[0, 2], base=SimConfig(engine="pybullet"))
    assert (table["engine"] == "mujoco").all() and (table["other_engine"] == "pybullet").all()
    pd.testing.assert_frame_equal(table[list(own.columns)], own, check_exact=True)
    assert table["nominal_reproduced"].all()  # the own-engine columns are the run's own engine
    np.testing.assert_array_equal(table["other_nominal_fitness"], there["nominal_fitness_sim"])
    for col in ("success_rate", "nominal_success", "robust_mean_fitness", "stands_rate"):
        np.testing.assert_array_equal(table[f"other_{col}"], there[col])
    # another engine, another fitness of the same chromosome
    assert not np.allclose(table["other_nominal_fitness"], table["nominal_fitness"])
    # an own-engine table passed in is used as it is
    again = cross_engine_screen(run, n_sims=1, seed=2, own=own)
    pd.testing.assert_frame_equal(again, table, check_exact=True)
    pd.testing.assert_frame_equal(cross_engine_screen(run, n_sims=1, seed=2, own=table), table, check_exact=True)
    with pytest.raises(ValueError, match="generations"):
        cross_engine_screen(run, n_sims=1, seed=2, own=own, generations=[1])


def test_transfer_directions_table_summaries_and_figure(runs, tmp_path):
    long = transfer_directions({"pybullet": [runs["pybullet"]], "mujoco": [runs["mujoco"]]}, n_sims=1, seed=0,
                               every=2)
    assert sorted(set(long["direction"])) == ["mujoco->pybullet", "pybullet->mujoco"]
    for direction, t in long.groupby("direction"):
        own, other = direction.split("->")
        assert (t["engine"] == own).all() and (t["other_engine"] == other).all()
        assert list(t["generation"]) == [0, 2] and (t["seed"] == 1).all()
        assert t["nominal_reproduced"].all()
    summ = direction_summaries(long)
    assert len(summ) == 2 and set(summ["last_generation"]) == {2}
    assert summ["transfer_generation"].isin([0, 2]).all()
    json.dumps(transfer_summary(long[long["direction"] == "mujoco->pybullet"]))  # JSON-able for summary.json
    fig = plot_cross_engine(long, title="tiny")
    assert len(fig.axes) == 4
    fig.savefig(tmp_path / "x.png", dpi=50)
    assert (tmp_path / "x.png").stat().st_size > 1000
    with pytest.raises(ValueError, match="evolved in mujoco"):
        transfer_directions({"pybullet": [runs["mujoco"]]}, n_sims=1)


def _table(rows):
    t = pd.DataFrame(rows, columns=["generation", "nominal_fitness", "success_rate", "other_success_rate",
                                    "other_robust_mean_fitness"])
    return t.assign(engine="pybullet", other_engine="mujoco")


def test_transfer_summary_rule():
    t = _table([
        (0, 10.0, 0.0, 0.25, 20.0),
        (1, 30.0, 0.5, 0.75, 25.0),
        (2, 40.0, 0.75, 0.75, 25.0),  # ties generation 1 in the other engine: the earlier one transfers best
        (3, 50.0, 1.0, 0.25, 30.0),  # the nominal best and last: fittest, rarely transfers
    ])
    s = transfer_summary(t)
    assert (s["transfer_generation"], s["nominal_best_generation"], s["last_generation"]) == (1, 3, 3)
    assert s["transfer_other_success_rate"] == 0.75 and s["last_other_success_rate"] == 0.25
    assert s["transfer_success_rate"] == 0.5 and s["nominal_best_success_rate"] == 1.0
    assert s["earlier_transfers_better"] and "an earlier generation transfers better" in s["message"]
    assert s["gap_trend"] > 0.5  # archived fitness minus the other engine's robust mean widens
    assert transfer_summary(t, rule="robust_mean")["transfer_generation"] == 3
    none = transfer_summary(t.assign(other_success_rate=0.0))
    assert none["transfer_generation"] == 3 and not none["earlier_transfers_better"]
    assert none["message"].startswith("no generation succeeds in mujoco")
    with pytest.raises(ValueError, match="lacks"):
        transfer_summary(t.drop(columns=["other_success_rate"]))
