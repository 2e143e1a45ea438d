"""f2 and f3 against the simulated adversary of tests/stochastic/test_adversary_mc.py on its 27 instances.

    python bench/adversary_check.py     # about 2 minutes on this shared 2-core machine

Prints one markdown row per instance: m, durations, n, f2 by the printed eq. 4.17, f2 corrected, f2 of the
simulated adversary (± standard error), the two z-scores, f3 likewise, the largest |z| of the per-vertex and
per-state checks, and the number of joint states the adversary saw; then the largest |z| of the corrected
objective over every check.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "persmon_planner"))
sys.path.insert(0, str(ROOT / "tests" / "stochastic"))

import numpy as np  # noqa: E402
import test_adversary_mc as T  # noqa: E402

from persmon_planner.stochastic import objective as ob  # noqa: E402


def main() -> None:
    print("| m | durations | n | f2 printed | f2 corrected | f2 simulated | z printed | z corrected | f3 printed | "
          "f3 corrected | f3 simulated | max abs z per state | max z below | max z above | joint states |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    zs = []
    for m, kind, s in T.CASES:
        _, model, pols = T._case(m, kind, s)
        miss = ob.team_miss(model, pols, "adversarial")
        sim = T.simulated_adversary(model, pols, [p.vertices[0] for p in pols], seed=1000 + s)
        c = T.compare(model, pols, sim, miss)
        old = ob.team_miss_thesis_product(model, pols)
        f2_old, f3_old = float(model.weight @ (1 - old)), float(np.min(model.phi * (1 - old)))
        z_old = (f2_old - c["f2"][1]) / c["f2"][2]
        zs.append(max(abs(c["z_f2"]), -c["lo"].min(), -c["hi"].min(), np.abs(c["state_z"]).max(),
                      -c["z_f3_lo"], -c["z_f3_hi"]))
        f2, f3 = c["f2"], c["f3"]
        print(f"| {m} | {kind} | {model.n} | {f2_old:.4f} | {f2[0]:.4f} | {f2[1]:.4f} ± {f2[2]:.4f} | "
              f"{z_old:+.1f} | {c['z_f2']:+.2f} | {f3_old:.4f} | {f3[0]:.4f} | {f3[1]:.4f} ± {f3[2]:.4f} | "
              f"{np.abs(c['state_z']).max():.2f} | {-c['lo'].min():+.2f} | {-c['hi'].min():+.2f} | "
              f"{len(sim['states'])} |", flush=True)
    print(f"\nlargest |z| of the corrected f2/f3 over every check: {max(zs):.2f}")


if __name__ == "__main__":
    main()
