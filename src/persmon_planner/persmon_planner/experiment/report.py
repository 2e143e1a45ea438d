"""``DIR/report.md`` and ``DIR/*.png`` from a sweep's results (no ROS).

Tables: per map, mean (sd over seeds) of ``idleness.avg`` and ``idleness.max`` per strategy and
team size.  Plots, like the figures of the patrolling papers: a metric against team size, one line
per strategy (mean over seeds, bars one sd), one panel per map (``<metric>.png``; one figure per
setting of the other swept keys, named after it); box plots over seeds per strategy and team size
(``box_<metric>.png``).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from .config import PARAM_COLUMNS

PLOT_METRICS = ("idleness.avg", "idleness.max")
GROUP = ("map", "algorithm", "robots", "seed")


def _variant_keys(rows: list[dict[str, Any]]) -> list[str]:
    """The other swept keys (more than one value among the rows), besides map/algorithm/robots/seed."""
    return [k for k in PARAM_COLUMNS if k not in GROUP and len({str(r.get(k)) for r in rows}) > 1] + \
        (["engine"] if len({r.get("engine") for r in rows}) > 1 else [])


def _variant(r: dict[str, Any], keys: list[str]) -> str:
    return ", ".join(f"{k}={r.get(k) if r.get(k) not in ('', None) else 'none'}" for k in keys)


def _num(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def _ms(vals: list[float]) -> str:
    v = np.asarray([x for x in vals if np.isfinite(x)])
    if not v.size:
        return "-"
    return f"{v.mean():.1f}" + (f" ({v.std(ddof=1):.1f})" if v.size > 1 else "")


def _slug(s: str) -> str:
    return "".join(c if c.isalnum() or c in "._=-" else "_" for c in s).strip("_")


def write_report(rows: list[dict[str, Any]], out: Path | str, title: str = "persmon experiment") -> Path:
    out = Path(out)
    ok = [r for r in rows if r.get("status") == "ok"]
    bad = [r for r in rows if r.get("status") != "ok"]
    keys = _variant_keys(ok)
    lines = [f"# {title}", "", f"{len(rows)} runs: {len(ok)} ok, {len(bad)} failed or timed out.", ""]
    walls = [_num(r.get("wall_s")) for r in rows]
    if walls:
        lines += [f"Wall time of the runs: {np.nansum(walls):.1f} s in all, {np.nanmean(walls):.3f} s per run "
                  f"(engines: {', '.join(sorted({str(r.get('engine')) for r in rows}))}).", ""]
    pngs = plot_all(ok, out, keys)
    by_var: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in ok:
        by_var[_variant(r, keys)].append(r)
    for var, rs in sorted(by_var.items()):
        for m in PLOT_METRICS:
            lines += [f"## {m}" + (f" ({var})" if var else ""), "",
                      "mean over seeds (sd); one table per map, sim s", ""]
            for mp in sorted({r["map"] for r in rs}):
                sub = [r for r in rs if r["map"] == mp]
                teams = sorted({int(r["robots"]) for r in sub})
                algs = sorted({r["algorithm"] for r in sub})
                lines += [f"**{mp}**", "", "| algorithm | " + " | ".join(f"{t} robots" for t in teams) + " |",
                          "|---|" + "---|" * len(teams)]
                for a in algs:
                    cells = [_ms([_num(r[m]) for r in sub if r["algorithm"] == a and int(r["robots"]) == t])
                             for t in teams]
                    lines.append(f"| {a} | " + " | ".join(cells) + " |")
                lines.append("")
    if pngs:
        lines += ["## Plots", ""] + [f"![{p.stem}]({p.name})" for p in pngs] + [""]
    if bad:
        lines += ["## Failed runs", "", "| cell | map | algorithm | robots | seed | status | reason |",
                  "|---|---|---|---|---|---|---|"]
        lines += [f"| {r['cell']} | {r['map']} | {r['algorithm']} | {r['robots']} | {r['seed']} | {r['status']} | "
                  f"{str(r.get('reason', '')).replace('|', '/')} |" for r in bad]
        lines.append("")
    path = out / "report.md"
    from .store import atomic_write

    atomic_write(path, "\n".join(lines))
    return path


def plot_all(rows: list[dict[str, Any]], out: Path, keys: list[str]) -> list[Path]:
    for old in [*out.glob("idleness.*.png"), *out.glob("box_idleness.*.png")]:  # a former report's plots
        old.unlink()
    if not rows:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_var: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        by_var[_variant(r, keys)].append(r)
    maps = sorted({r["map"] for r in rows})
    algs = sorted({r["algorithm"] for r in rows})
    colors = {a: plt.cm.tab20(i % 20) for i, a in enumerate(algs)}
    paths = []
    ncol = min(4, len(maps))
    nrow = (len(maps) + ncol - 1) // ncol
    for var, rs in sorted(by_var.items()):
        suffix = f"_{_slug(var)}" if var else ""
        for m in PLOT_METRICS:
            fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False)
            for i, mp in enumerate(maps):
                ax = axes[i // ncol][i % ncol]
                for a in algs:
                    sub = [r for r in rs if r["map"] == mp and r["algorithm"] == a]
                    teams = sorted({int(r["robots"]) for r in sub})
                    if not teams:
                        continue
                    vals = [[_num(r[m]) for r in sub if int(r["robots"]) == t] for t in teams]
                    mean = [np.nanmean(v) if np.isfinite(v).any() else np.nan for v in vals]
                    sd = [np.nanstd(v) if np.isfinite(v).any() else np.nan for v in vals]
                    ax.errorbar(teams, mean, yerr=sd, marker="o", ms=3, capsize=2, color=colors[a], label=a)
                ax.set_title(mp, fontsize=9)
                ax.set_xlabel("robots")
                ax.set_ylabel(m + " (sim s)")
                ax.grid(alpha=0.3)
            for j in range(len(maps), nrow * ncol):
                axes[j // ncol][j % ncol].axis("off")
            leg: dict[str, Any] = {}
            for ax in axes.flat:  # every strategy once, whichever panel has it
                for h, lab_ in zip(*ax.get_legend_handles_labels()):
                    leg.setdefault(lab_, h)
            lab = list(leg)
            if lab:
                fig.legend(list(leg.values()), lab, loc="lower center", ncol=min(len(lab), 7), fontsize=7,
                           frameon=False)
            fig.suptitle(m + (f" ({var})" if var else ""), fontsize=10)
            fig.tight_layout(rect=(0, 0.04 + 0.02 * (len(lab) // 7), 1, 0.97))
            p = out / f"{_slug(m)}{suffix}.png"
            fig.savefig(p, dpi=90)
            plt.close(fig)
            paths.append(p)
            # box plots over seeds: per map, a box per (team size, strategy)
            fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False)
            for i, mp in enumerate(maps):
                ax = axes[i // ncol][i % ncol]
                teams = sorted({int(r["robots"]) for r in rs if r["map"] == mp})
                w = 0.8 / max(len(algs), 1)
                for ai, a in enumerate(algs):
                    data, pos = [], []
                    for ti, t in enumerate(teams):
                        v = [_num(r[m]) for r in rs if r["map"] == mp and r["algorithm"] == a and int(r["robots"]) == t]
                        v = [x for x in v if np.isfinite(x)]
                        if v:
                            data.append(v)
                            pos.append(ti + (ai - (len(algs) - 1) / 2) * w)
                    if data:
                        bp = ax.boxplot(data, positions=pos, widths=w * 0.9, patch_artist=True, manage_ticks=False,
                                        flierprops={"markersize": 2})
                        for b in bp["boxes"]:
                            b.set_facecolor(colors[a])
                ax.set_xticks(range(len(teams)), [str(t) for t in teams])
                ax.set_title(mp, fontsize=9)
                ax.set_xlabel("robots")
                ax.set_ylabel(m + " (sim s)")
                ax.grid(alpha=0.3, axis="y")
            for j in range(len(maps), nrow * ncol):
                axes[j // ncol][j % ncol].axis("off")
            handles = [plt.Rectangle((0, 0), 1, 1, color=colors[a]) for a in algs]
            fig.legend(handles, algs, loc="lower center", ncol=max(1, min(len(algs), 7)), fontsize=7, frameon=False)
            fig.suptitle(f"{m} over seeds" + (f" ({var})" if var else ""), fontsize=10)
            fig.tight_layout(rect=(0, 0.04 + 0.02 * (len(algs) // 7), 1, 0.97))
            p = out / f"box_{_slug(m)}{suffix}.png"
            fig.savefig(p, dpi=90)
            plt.close(fig)
            paths.append(p)
    return paths
