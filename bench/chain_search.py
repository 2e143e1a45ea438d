"""Distributed local moves with and without each holder's Algorithm 5 (``chain_search``).

One command: ``python bench/chain_search.py [--quick]``.  On 4.9.1 instances (n = 20, 3 robots,
regions with random walks, objective f) the token ring of ``persmon_robot.token_ring`` runs to
convergence on the in-memory network of the tests (``tests/distributed/netsim.py``); the table gives
f / f of the centralised ascent (4.6.2) under the same patrol rule (each robot on its start region,
admissible patrol chains of ``stochastic.mixing``), simulated seconds, token messages, wall seconds, and
the final chains' largest diagonal (robots with two or more vertices) and worst mean first-passage time.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for p in ("src/persmon_planner", "src/persmon_robot", "src/persmon_msgs_json", "tests/distributed"):
    sys.path.insert(0, str(ROOT / p))

from netsim import Network  # noqa: E402

from persmon_planner.instance.generate import random_stochastic_instance  # noqa: E402
from persmon_planner.replan import random_walk, regions  # noqa: E402
from persmon_planner.stochastic.api import evaluate_markov  # noqa: E402
from persmon_planner.stochastic.mixing import mean_hitting_times  # noqa: E402
from persmon_planner.stochastic.multi import centralized_ascent  # noqa: E402
from persmon_planner.stochastic.objective import as_model  # noqa: E402
from persmon_robot.token_ring import LocalMoveAgent  # noqa: E402


def main() -> None:
    seeds = (1,) if "--quick" in sys.argv else (1, 2)
    print("| instance seed | chain_search | centralised f | start / centralised | final / centralised | sim s | "
          "messages | wall s | max diagonal | worst hitting time |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for seed in seeds:
        inst = random_stochastic_instance(20, seed=seed)
        team = {r: random_walk(inst, vs) for r, vs in enumerate(regions(inst, 3))}
        model = as_model(inst)
        c = centralized_ascent(model, 3, "random", seed=0, vertex_sets=[p.vertices for p in team.values()],
                               patrol=True).value
        f0 = evaluate_markov(inst, list(team.values()))["expected_reward"]
        for cs in (False, True):
            net = Network({r: LocalMoveAgent(r, inst, team, chain_search=cs) for r in team})
            w = time.time()
            net.start()
            end = net.run(20000.0, stop=lambda n: n.all_converged())
            w = time.time() - w
            pols = [net.agents[r].policy for r in sorted(net.agents)]
            f = evaluate_markov(inst, pols)["expected_reward"]
            dmax = max(float(p.matrix.diagonal().max()) for p in pols if len(p.vertices) > 1)
            hmax = max(float(mean_hitting_times(model.space(p.vertices), p.matrix).max()) for p in pols)
            print(f"| {seed} | {cs} | {c:.3f} | {f0 / c:.3f} | {f / c:.3f} | {end:.0f} | {net.sent} | {w:.1f} | "
                  f"{dmax:.3f} | {hmax:.0f} |", flush=True)


if __name__ == "__main__":
    main()
