"""Demo plots, run helpers and the patrolling_sim rows, without processes."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.demo import default_timeout, team_f
from persmon_planner.instance.generate import random_knn_instance
from persmon_planner.latency.walks import TimedWalk
from persmon_planner.plotting import latency_series, predicted_visit_rates, save_markov_maps, save_patrol_figure
from persmon_planner.runs import patrolling_sim_rows
from persmon_robot.motion import MarkovMotion, WalkMotion


def test_predicted_visit_rates_against_simulated_chain():
    """Renewal-reward visit rates against the robot's own sampled chain over a long run."""
    inst = random_knn_instance(7, seed=5, size=20)
    vs = [0, 2, 3, 5]
    L = inst.length_matrix[np.ix_(vs, vs)]
    rng = np.random.default_rng(1)
    P = np.where(np.isfinite(L) & ~np.eye(4, dtype=bool), rng.uniform(0.2, 1, (4, 4)), 0.0) + 0.3 * np.eye(4)
    P /= P.sum(1, keepdims=True)
    T = 60000.0
    b = MarkovMotion(inst, vs, P, seed=3).visits(0, T)
    observed = np.bincount(b.vertex, minlength=inst.n) / T
    pred = predicted_visit_rates(inst, [(vs, P)])
    assert set(np.nonzero(pred)[0]) == set(vs)
    np.testing.assert_allclose(observed[vs], pred[vs], rtol=0.05)


def test_team_f_time_average():
    moves = [{"time": 100.0, "f": 2.0}, {"time": 300.0, "f": 4.0}]
    final, avg = team_f(1.0, moves, 0.0, 400.0)
    assert final == 4.0 and avg == pytest.approx((100 * 1 + 200 * 2 + 100 * 4) / 400)
    assert team_f(1.5, [], 0.0, 10.0) == (1.5, 1.5)


def test_default_timeout_covers_the_run():
    # the README's markov example: 4000 sim s at 30x takes 133 wall s, more than the old fixed 120 s
    assert default_timeout(4000, 30) > 4000 / 30 + 30
    assert default_timeout(798, 60) >= 798 / 60 + 60


def test_patrolling_sim_rows_small_example():
    node = np.array([0, 1, 0, 1, 0])
    robot = [0, 1, 0, 1, 0]
    arrive = [0.0, 5.0, 10.0, 25.0, 30.0]
    idl, tr = patrolling_sim_rows(node, robot, arrive, start=0.0, end=40.0, period=20.0)
    assert [r[3] for r in idl] == [0.0, 5.0, 10.0, 20.0, 20.0]
    # at t = 20: samples 0, 5, 10 -> min (skips < 0.1 as monitor.cpp) 5, avg 5, max 10; t = 40: all five
    assert tr[0] == (20.0, 5.0, 5.0, pytest.approx(np.std([0, 5, 10])), 10.0, 0)
    assert tr[1][0] == 40.0 and tr[1][2] == pytest.approx(11.0) and tr[1][4] == 20.0


def test_figures_are_written(tmp_path):
    inst = random_knn_instance(8, seed=2, size=30)
    inst.vertices[0].latency = 40.0  # one constrained vertex; the rest grey rows
    walk = TimedWalk([0, 3, 5])
    b = WalkMotion(inst, walk).visits(0, 300)
    p = save_patrol_figure(tmp_path / "p.png", inst, [walk], b.vertex, b.arrive, b.depart, 300.0)
    assert p.stat().st_size > 20_000
    S = latency_series(inst.n, b.vertex, b.arrive, b.depart, np.array([299.0]))
    assert np.isnan(S[1, 0]) or S[1, 0] >= 0
    n = inst.n
    q = save_markov_maps(tmp_path / "m.png", inst, np.linspace(0, 1, n), np.linspace(0, 1, n),
                         np.full(n, 0.5), np.full(n, np.nan))
    assert q.stat().st_size > 20_000
