"""Game data validation, range parsing, chapter-5 instances and the CLI's argument checks."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from persmon_planner.game.cli import add_parser
from persmon_planner.game.instances import INSTANCE1_PHI, chapter5_instance, resolve_instance
from persmon_planner.game.spec import GameSpec, Uniform, UniformInt, parse_range
from persmon_planner.instance import InstanceError


def test_parse_range_and_distributions():
    assert parse_range("90:110", integer=True) == (90, 110)
    assert parse_range("3.5", integer=False) == (3.5, 3.5)
    with pytest.raises(ValueError):
        parse_range("a:b", integer=True)
    with pytest.raises(ValueError):
        UniformInt(10, 5)
    t, w = UniformInt(90, 110).nodes()
    assert len(t) == 21 and np.isclose(w.sum(), 1)
    t3, _ = UniformInt(200, 1000).nodes(3)
    assert list(t3) == [333.0, 600.0, 867.0]
    assert np.allclose(Uniform(0, 10).cdf([-1, 5, 11]), [0, 0.5, 1])


def test_gamespec_rejects_bad_data():
    lg = np.array([[np.inf, 1.5], [1.0, np.inf]])
    with pytest.raises(InstanceError, match="integer"):
        GameSpec(lengths=lg, phi=np.ones(2), L=3, psi=1, rho=1)
    ok = np.array([[np.inf, 1.0], [1.0, np.inf]])
    with pytest.raises(InstanceError, match="L"):
        GameSpec(lengths=ok, phi=np.ones(2), L=0, psi=1, rho=1)
    with pytest.raises(InstanceError, match="phi"):
        GameSpec(lengths=ok, phi=np.ones(3), L=2, psi=1, rho=1)
    with pytest.raises(InstanceError, match="outgoing"):
        GameSpec(lengths=np.array([[np.inf, 1.0], [np.inf, np.inf]]), phi=np.ones(2), L=2, psi=1, rho=1)


def test_chapter5_instances():
    i1 = chapter5_instance(1, seed=0)
    assert i1.n == 7 and list(i1.phi) == INSTANCE1_PHI and i1.strongly_connected
    i2 = chapter5_instance(2, seed=0)
    assert i2.n == 12 and (i2.phi >= 20).all() and (i2.phi <= 50).all()
    assert resolve_instance("ch5:2:n=12", seed=1).n == 12
    spec = GameSpec.from_instance(i1, L=8, psi=5, rho=5)
    assert not np.isfinite(np.diag(spec.lengths)).any()


def test_cli_parser_registers_game():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command")
    add_parser(sub)
    a = ap.parse_args(["game", "ch5:1", "--L", "8", "--psi", "5", "--rho", "5", "--json"])
    assert a.T == "90:110" and a.lam == "0:10" and a.attackers == 100 and a.json and callable(a.func)
    bad = ap.parse_args(["game", "ch5:1", "--L", "8", "--psi", "5", "--rho", "5", "--attackers", "0"])
    with pytest.raises(ValueError, match="attackers"):
        bad.func(bad)


def test_cli_json_end_to_end_small(tmp_path, capsys):
    """A short run of ``persmon game`` through the subcommand: the JSON has the required fields."""
    import json

    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command")
    add_parser(sub)
    fig = tmp_path / "fig.png"
    args = ap.parse_args(["game", "ch5:1", "--L", "8", "--psi", "5", "--rho", "5", "--T", "90:110", "--lambda", "0:10",
                          "--attackers", "8", "--max-evals", "25", "--renege-mc", "5", "--seed", "3",
                          "--figure", str(fig), "--json", "--compare-model", "bayes", "--samples", "20"])
    assert args.func(args) == 0
    res = json.loads(capsys.readouterr().out)
    for k in ("P_lim", "P_inf"):
        r = res[k]
        # every attacker reneges, is captured or succeeds; the fractions are counts out of 8
        assert r["renege_fraction"] + r["capture_fraction"] + r["success_fraction"] == pytest.approx(1.0)
        assert all(abs(8 * r[k] - round(8 * r[k])) < 1e-9 for k in ("renege_fraction", "capture_fraction"))
        assert r["mean_attacker_payoff"] == -r["mean_defender_payoff"]  # psi = rho: zero sum
        assert r["attackers"] == 8 and np.allclose(np.array(r["chain"]).sum(axis=1), 1, atol=1e-5)
        assert sum(map(sum, r["table_count"])) == 8
        bayes = r["other_models"]["bayes"]["renege_fraction"]
        assert abs(8 * bayes - round(8 * bayes)) < 1e-9 and 0 <= bayes <= 1
    # the reported objectives are those of the returned chains (recomputed here from the chain), and
    # the searches found better chains than their start
    from persmon_planner.game.defender import DefenderModel, objective_inf, objective_lim
    from persmon_planner.game.instances import chapter5_instance
    from persmon_planner.game.spec import GameSpec, Uniform, UniformInt

    spec = GameSpec.from_instance(chapter5_instance(1, seed=3), L=8, psi=5.0, rho=5.0)  # --seed 3
    dm = DefenderModel(T=UniformInt(90, 110), Lambda=Uniform(0.0, 10.0))
    P_lim, P_inf = np.array(res["P_lim"]["chain"]), np.array(res["P_inf"]["chain"])
    assert objective_lim(spec, P_lim / P_lim.sum(axis=1, keepdims=True), dm) == pytest.approx(
        res["P_lim"]["f_lim"], abs=1e-4)
    assert objective_inf(spec, P_inf / P_inf.sum(axis=1, keepdims=True)) == pytest.approx(
        res["P_inf"]["f_inf"], abs=1e-4)
    assert res["P_lim"]["f_lim"] < res["P_start"]["f_lim"] - 1e-6
    assert res["P_inf"]["f_inf"] < res["P_start"]["f_inf"] - 1e-6
    assert fig.exists() and fig.stat().st_size > 1000
    from persmon_planner.game.cli import format_text

    text = format_text(res)
    assert "mean attacker payoff" in text and "6.67-10.00" in text and "bayes attackers" in text


def test_cli_robust_defender_json_small(capsys):
    """``--defender robust``: P_robust beside P_lim and P_inf, and cross[strategy][model] for each model named.

    Each cross cell (attackers of that model played by ``simulate.play_attacker`` against that chain) is held
    against the robust objective's prediction for the same chain and model (``predicted``: CRN walks with
    Lambda integrated, an independent estimator, see tests/game/test_robust.py) within 4 combined standard
    errors, renege fraction and payoff: the table's cells are what their labels say.  The claim that P_robust
    lowers the worst case is tested on fresh attackers in
    ``test_robust.py::test_robust_defender_lowers_the_worst_case_against_fresh_simulated_attackers``.
    """
    import json

    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command")
    add_parser(sub)
    models = ["oracle", "mle", "bayes"]
    A = 60
    args = ap.parse_args(["game", "ch5:1", "--L", "8", "--psi", "5", "--rho", "5", "--attackers", str(A),
                          "--max-evals", "15", "--renege-mc", "0", "--seed", "1", "--figure", "none", "--json",
                          "--defender", "robust", "--models", ",".join(models), "--robust-attackers", "40",
                          "--robust-evals", "6", "--samples", "10"])
    assert args.func(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["P_robust"]) >= set(res["P_lim"]) - {"optimisation"}
    assert set(res["cross"]) == {"P_lim", "P_inf", "P_robust"}
    phi = np.array(INSTANCE1_PHI)
    # graph seed 1: oracle attackers renege often, mle ones rarely, so a cell of the wrong model would fail
    assert res["P_lim"]["predicted"]["oracle"]["renege"] > res["P_lim"]["predicted"]["mle"]["renege"] + 0.2
    for name, row in res["cross"].items():
        assert set(row) == set(models)
        pred = res[name]["predicted"]
        assert res[name]["worst_case_predicted"] == pytest.approx(max(p["payoff"] for p in pred.values()))
        for m, c in row.items():
            assert -5 <= c["mean_attacker_payoff"] <= phi.max()
            f = c["renege_fraction"]
            se_ren = np.hypot(pred[m]["renege_se"], np.sqrt(max(f * (1 - f), 1 / A) / A))
            assert abs(f - pred[m]["renege"]) < 4 * se_ren, (name, m, c, pred[m])
            se_pay = np.hypot(pred[m]["payoff_se"], c["attacker_payoff_se"])
            assert abs(c["mean_attacker_payoff"] - pred[m]["payoff"]) < 4 * se_pay, (name, m, c, pred[m])
    opt = res["P_robust"]["optimisation"]
    # the chain kept is the candidate (warm starts, best responses, searches) best on the validation attackers
    cands = opt["candidates"]
    assert {"P_lim", "P_inf", "BR_oracle", "BR_mle"} <= set(cands)
    assert opt["start"] == min(cands, key=lambda k: cands[k]["validation_score"])
    assert opt["value"] == pytest.approx(cands[opt["start"]]["worst"])
    bad = ap.parse_args(["game", "ch5:1", "--L", "8", "--psi", "5", "--rho", "5", "--models", "mle,nope"])
    with pytest.raises(ValueError, match="--models"):
        bad.func(bad)
