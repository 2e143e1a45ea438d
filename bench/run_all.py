"""Run every benchmark in turn: ``make bench`` (full) or ``make bench BENCH_ARGS=--quick``.

Each script prints its own tables and writes its plots to ``bench/out/``; see bench/README.md.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = ["latency.py", "stochastic.py", "game.py", "online.py", "execution.py"]


def main(argv: list[str]) -> int:
    code = 0
    for name in SCRIPTS:
        print(f"\n===== bench/{name} {' '.join(argv)}", flush=True)
        code |= subprocess.call([sys.executable, str(HERE / name), *argv])
    return code


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
