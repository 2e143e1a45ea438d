"""Distributed local moves across processes (thesis 4.7, 4.9.3): robots improve their chains by token passing."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from persmon_msgs_json import Plan
from persmon_planner.instance import save_instance
from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.plans import plan_to_chains
from persmon_planner.stochastic.api import MarkovPolicy, evaluate_markov
from persmon_planner.stochastic.mixing import mean_hitting_times, patrol_violation
from persmon_planner.stochastic.multi import centralized_ascent
from persmon_planner.stochastic.objective import as_model
from persmon_planner.stochastic.simulate import monte_carlo


@pytest.mark.heavy(106)
def test_distributed_run_reaches_the_centralised_ascent(tmp_path):
    inst = random_stochastic_instance(20, seed=1)  # 4.9.1's construction
    path = tmp_path / "s20.json"
    save_instance(inst, path)
    out = tmp_path / "dist"
    exe = Path(sys.executable).parent / "persmon"
    # The protocol's timeouts are simulated seconds (reply 5, token 30), so on a loaded machine, where a message
    # takes longer in wall time, more tokens time out and are regenerated and the ring searches longer: quiet, 16
    # moves in 7 rounds, the last at t=116; in CI runs the last at t=1533 (free clock, 30x) and at t=1774 (35 moves
    # in 14 rounds; lockstep at 60x, which shortens every timeout in wall time).  Lockstep (computation holds time
    # back) at 40x, 2400 sim s, and each robot tested from its own last change below.
    p = subprocess.run([str(exe), "demo", "--kind", "markov", "--distributed", "--chain-search", "--instance",
                        str(path), "--robots", "3", "--duration", "2400", "--speed", "40", "--pace", "lockstep",
                        "--out", str(out),
                        "--timeout", "250"], capture_output=True, text=True, timeout=400)
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads((out / "summary.json").read_text())
    dist = s["distributed"]
    assert dist["converged"] and dist["objective"], dist
    # the last team view, recomputed from scratch, is what the monitor reported
    final = dist["objective"][-1]
    vsets = [[inst.idx(v) for v in vs] for vs in final["partition"].values()]
    assert sorted(v for vs in vsets for v in vs) == list(range(inst.n))  # a partition of V
    start = Plan.from_json(s["plans"][0])
    f0 = evaluate_markov(inst, [MarkovPolicy(v, P) for v, P in plan_to_chains(inst, start).values()])
    # 4.6.2 under the robots' rules: each robot patrols its start region (admissible patrol chains,
    # stochastic.mixing), from the plan's own chains
    start_chains = list(plan_to_chains(inst, start).values())
    central = centralized_ascent(as_model(inst), 3, "random", seed=0, vertex_sets=[v for v, _ in start_chains],
                                 start=[P for _, P in start_chains], patrol=True).value
    print(f"\ndistributed f = {final['f']:.4f} (start {f0['expected_reward']:.4f}); centralised 4.6.2 "
          f"{central:.4f}; ratio {final['f'] / central:.4f}; {len(dist['objective'])} adopted moves, "
          f"{dist['messages']} token messages, {dist['rounds']} rounds")
    assert final["f"] > f0["expected_reward"]
    assert final["f"] >= 0.95 * central
    # the agreed chains (the last team view the robots' token messages gave the monitor) ...
    model = as_model(inst)
    agreed = {int(r): MarkovPolicy([inst.idx(v) for v in final["partition"][r]], np.asarray(final["chains"][r]))
              for r in final["partition"]}
    for r, pol in agreed.items():
        assert patrol_violation(model.space(pol.vertices), pol.matrix) is None, r  # irreducible, mixing bound
    # ... and f of them by an independent simulation of the problem statement (4.2), run long against their
    # mixing (worst mean first-passage time about 1200 here; window 40 times that)
    H = max(mean_hitting_times(model.space(p.vertices), p.matrix).max() for p in agreed.values())
    mc = monte_carlo(inst, list(agreed.values()), replicas=24, window=40 * H, burn_in=4 * H, events_per_vertex=400,
                     seed=0)
    print(f"agreed chains: worst mean first-passage {H:.0f}; f by simulation {mc.f:.4f} +- {mc.f_se:.4f} "
          f"(reported {final['f']:.4f})")
    assert abs(mc.f - final["f"]) <= 4 * mc.f_se + 1e-3 * final["f"], (mc.f, mc.f_se, final["f"])
    # what the robots actually ran, from their recorded visits once the last change of each robot's chain has
    # taken effect (switch delay, then at most a diameter of transit; a move changes two robots' chains): each
    # robot stays on its agreed vertex set and its transitions out of each vertex follow the agreed chain's row
    # (G-test of the transition counts against the chain, all rows with >= 20 departures pooled; a transition
    # the chain forbids fails outright)
    changed: dict[int, float] = {}
    before = None
    for e in dist["objective"]:
        now = {int(r): (e["partition"][r], e["chains"][r]) for r in e["partition"]}
        changed.update({r: e["time"] for r, c in now.items() if before is None or before.get(r) != c})
        before = now
    settle = {r: t + 10.0 + float(inst.distance.max()) + 1.0 for r, t in changed.items()}
    seq: dict[int, list[int]] = {}
    with open(out / "visits.csv") as fh:
        for row in csv.DictReader(fh):
            r = int(row["robot"])
            if float(row["arrive"]) >= settle[r]:
                seq.setdefault(r, []).append(inst.idx(row["vertex"]))
    G, df, tested = 0.0, 0, 0
    for rid, pol in agreed.items():
        mine = pol.vertices
        walk = seq.get(rid, [])
        assert len(walk) > 50, (rid, len(walk), settle)
        assert set(walk) <= set(mine), (rid, sorted(set(walk) - set(mine)))
        pos = {v: k for k, v in enumerate(mine)}
        C = np.zeros((len(mine), len(mine)))
        for a, b in zip(walk, walk[1:]):
            C[pos[a], pos[b]] += 1
        forbidden = (C > 0) & (pol.matrix <= 0)
        assert not forbidden.any(), (rid, np.argwhere(forbidden))
        for a in range(len(mine)):
            n_a = C[a].sum()
            if n_a < 20:
                continue
            supp = pol.matrix[a] > 0
            expect = n_a * pol.matrix[a][supp]
            obs = C[a][supp]
            G += 2.0 * float(np.sum(np.where(obs > 0, obs * np.log(np.where(obs > 0, obs, 1.0) / expect), 0.0)))
            df += int(supp.sum()) - 1
            tested += int(n_a)
    p_value = float(chi2.sf(G, df)) if df else 1.0
    after = {r: round(t) for r, t in settle.items()}
    print(f"visits after t = {after} (per robot): {tested} transitions in rows with >= 20 departures; "
          f"G = {G:.1f} on {df} degrees of freedom, p = {p_value:.3g}")
    assert tested >= 500 and df >= 3, (tested, df)
    assert p_value > 1e-4, (G, df)
    assert (out / "partition.png").stat().st_size > 10_000
