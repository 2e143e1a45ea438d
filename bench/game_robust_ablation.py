"""Ablation of the robust defender's search (issue 12): the first version (max only, warm starts P_lim and
P_inf, the better in-sample result kept) against the current one (mean tie-break, best responses as warm
starts, the candidate kept chosen on validation attackers), same budgets and random numbers.

``python bench/game_robust_ablation.py [--only 0,2]`` (runs of ``bench/game.py``'s ROBUST_RUNS); writes
``bench/out/game_robust_ablation-<i>.json`` and prints, per run, both versions' held-out worst case and
mle payoff (400 attackers per model, the cross table's).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "persmon_planner"))
sys.path.insert(0, str(ROOT / "bench"))

from game import ROBUST_BUDGET, ROBUST_RUNS  # noqa: E402

import persmon_planner.game.robust as robust  # noqa: E402
from persmon_planner.game.experiment import GameConfig, run_game  # noqa: E402
from persmon_planner.game.instances import resolve_instance  # noqa: E402

_current = robust.robust_defender


def first_version(spec, objectives, starts, *, validation=None, **kw):
    """The search as first landed: no tie-break, no best responses, no validation."""
    return _current(spec, objectives, starts, tie_break=0.0, best_response_evals=0, searches=len(starts), **kw)


def main() -> int:
    only = [int(x) for x in sys.argv[sys.argv.index("--only") + 1].split(",")] if "--only" in sys.argv else [0, 2]
    for idx in only:
        label, name, seed, L, psi, T, _thesis = ROBUST_RUNS[idx]
        attackers, evals, ratt, revals = ROBUST_BUDGET[name]
        cfg = GameConfig(L=L, psi=psi, rho=psi, T=T, Lambda=(0.0, 10.0), attackers=attackers, seed=seed,
                         samples=50, max_evals=evals, renege_mc=0, include_start=False, defender="robust",
                         robust_attackers=ratt, robust_evals=revals)
        robust.robust_defender = first_version
        t = time.perf_counter()
        res = run_game(resolve_instance(name, seed=seed), cfg)
        robust.robust_defender = _current
        cross = res["cross"]
        row = {"label": label, "wall_s": round(time.perf_counter() - t, 1), "budget": [attackers, evals, ratt, revals],
               "cross": cross, "start": res["P_robust"]["optimisation"]["start"]}
        (ROOT / "bench" / "out" / f"game_robust_ablation-{idx}.json").write_text(json.dumps(row, indent=1) + "\n")
        worst = {s: max(c["mean_attacker_payoff"] for c in cross[s].values()) for s in cross}
        mle = {s: cross[s]["mle"]["mean_attacker_payoff"] for s in cross}
        print(f"| {label} | first version | {worst['P_robust']:.2f} | {mle['P_robust']:.2f} "
              f"| P_lim {worst['P_lim']:.2f} / {mle['P_lim']:.2f} | {row['wall_s']} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
