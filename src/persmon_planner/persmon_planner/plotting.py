"""Plots people would rather look at than read: walks on the graph, latency over time."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .instance.model import Instance
from .latency.walks import TimedWalk, expand


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` as a PNG at ``path`` (parents created) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi)
    plt.close(fig)
    return p


def _graph(ax, inst: Instance) -> None:
    xy = inst.xy
    for e in inst.edges:
        i, j = inst.index[e.source], inst.index[e.target]
        ax.plot(xy[[i, j], 0], xy[[i, j], 1], color="0.85", lw=1, zorder=1)
    ax.scatter(xy[:, 0], xy[:, 1], s=60, color="white", edgecolor="0.3", zorder=3)
    for k, vid in enumerate(inst.ids):
        ax.annotate(str(vid), xy[k], fontsize=7, ha="center", va="center", zorder=4)
    ax.set_aspect("equal")


def plot_walks(ax, inst: Instance, walks: list[TimedWalk], arrows: bool = True) -> None:
    """Each robot's expanded walk (shortest paths included) in its own colour, with an arrow on
    every edge in the direction of travel (one ``quiver`` per robot: 50 robots on 500 vertices drew
    thousands of annotations and the auto-placed legend took minutes; the legend names at most 10
    robots, and is placed with ``best`` only for a few lines)."""
    import matplotlib.pyplot as plt

    _graph(ax, inst)
    cmap = plt.get_cmap("tab10")
    xy = inst.xy
    span = float(np.ptp(xy, axis=0).max()) if len(xy) > 1 else 1.0
    for r, w in enumerate(walks):
        vs = expand(inst, w).vertex
        seq = list(vs) + [vs[0]]
        off = (r - (len(walks) - 1) / 2) * min(0.006, 0.03 / max(len(walks), 1)) * span  # side by side, 3 % at most
        col = cmap(r % 10)
        ax.plot(xy[seq, 0] + off, xy[seq, 1] + off, color=col, lw=2, alpha=0.8, zorder=2,
                label=f"robot {r}" if r < 10 else None)
        if arrows:
            pairs = np.array([(a, b) for a, b in zip(seq[:-1], seq[1:]) if a != b], dtype=int).reshape(-1, 2)
            if len(pairs):
                p, q = xy[pairs[:, 0]] + off, xy[pairs[:, 1]] + off
                tail, d = p + 0.45 * (q - p), 0.1 * (q - p)
                ax.quiver(tail[:, 0], tail[:, 1], d[:, 0], d[:, 1], color=col, angles="xy", scale_units="xy",
                          scale=1, width=0.004, headwidth=5, headlength=6, headaxislength=5, zorder=5)
    if walks:
        ax.legend(fontsize=7, loc="best" if len(walks) <= 4 and inst.n <= 60 else "upper right",
                  title=f"{len(walks)} robots" if len(walks) > 10 else None)
    ax.set_title("walks (arrows: direction of travel)")


def plot_latency_heatmap(ax, inst: Instance, vertex: np.ndarray, arrive: np.ndarray, depart: np.ndarray,
                         t_end: float, bins: int = 600):
    """latency / r(v) per vertex (rows) over time (columns), green 0 to red 1; unconstrained vertices
    grey; black marks where a vertex's latency exceeded r(v) (a violation).  Before its first visit a
    vertex's latency is the time since the start (as the viz node shows it).  Returns the image."""
    import matplotlib.pyplot as plt

    t = np.linspace(0, t_end, bins)
    S = latency_series(inst.n, vertex, arrive, depart, t)
    S = np.where(np.isnan(S), t[None, :], S)  # before its first visit a vertex is as stale as the run is old
    r = inst.r[:, None]
    F = np.where(np.isfinite(r), S / np.where(np.isfinite(r) & (r > 0), r, 1.0), np.nan)
    cmap = plt.get_cmap("RdYlGn_r").with_extremes(bad="0.8")
    im = ax.imshow(np.ma.masked_invalid(np.minimum(F, 1.0)), aspect="auto", cmap=cmap, vmin=0, vmax=1,
                   interpolation="nearest", extent=(0, t_end, inst.n - 0.5, -0.5))
    vi, ti = np.nonzero(F > 1 + 1e-9)
    if len(vi):
        ax.scatter(t[ti], vi, marker="|", color="black", s=30, lw=1, label="latency > r(v)")
        ax.legend(fontsize=7, loc="upper right")
    if inst.n <= 60:  # beyond, one label per row is unreadable: matplotlib's own ticks (row numbers)
        ax.set_yticks(range(inst.n))
        ax.set_yticklabels([str(v) for v in inst.ids], fontsize=7)
    ax.set_xlabel("simulated time")
    ax.set_ylabel("vertex" if inst.n <= 60 else "vertex (row in the instance)")
    n_viol = len(set(vi.tolist()))
    ax.set_title("latency / r(v) (grey: unconstrained)" + (f"; {n_viol} vertices violated" if n_viol else
                                                            "; no violation"))
    plt.colorbar(im, ax=ax, fraction=0.04, pad=0.02)
    return im


def latency_series(n: int, vertex: np.ndarray, arrive: np.ndarray, depart: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Time since the last departure from each vertex at times ``t`` (nan before the first visit);
    while a robot is at the vertex it is 0.  Shape (n, len(t))."""
    out = np.full((n, len(t)), np.nan)
    for v in range(n):
        m = vertex == v
        if not m.any():
            continue
        a, d = arrive[m], depart[m]
        o = np.argsort(a)
        a, d = a[o], np.maximum.accumulate(d[o])
        k = np.searchsorted(a, t, side="right") - 1
        ok = k >= 0
        val = np.full(len(t), np.nan)
        val[ok] = np.maximum(t[ok] - d[k[ok]], 0.0)
        out[v] = val
    return out


def plot_latency(ax, inst: Instance, vertex: np.ndarray, arrive: np.ndarray, depart: np.ndarray,
                 t_end: float, vertices: list[int] | None = None) -> None:
    """Latency-over-time sawtooth per vertex with its constraint r(v) dashed."""
    import matplotlib.pyplot as plt

    t = np.linspace(0, t_end, 2000)
    S = latency_series(inst.n, vertex, arrive, depart, t)
    cmap = plt.get_cmap("tab20")
    show = vertices if vertices is not None else list(range(inst.n))
    for c, v in enumerate(show):
        col = cmap(c % 20)
        ax.plot(t, S[v], color=col, lw=1, label=str(inst.ids[v]))
        if np.isfinite(inst.r[v]):
            ax.axhline(inst.r[v], color=col, lw=0.8, ls="--")
    ax.set_xlabel("simulated time")
    ax.set_ylabel("time since last visit")
    ax.set_title("latency over time (dashed: r(v))")
    ax.legend(fontsize=6, ncol=2, loc="upper right")


def save_patrol_figure(path: str | Path, inst: Instance, walks: list[TimedWalk] | None, vertex: np.ndarray,
                       arrive: np.ndarray, depart: np.ndarray, t_end: float) -> Path:
    """One PNG: the walks on the graph (left) and latency over time (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(14, 5.8), gridspec_kw={"width_ratios": [1, 1.3]})
    if walks:
        plot_walks(axes[0], inst, walks)
    else:
        _graph(axes[0], inst)
    plot_latency_heatmap(axes[1], inst, vertex, arrive, depart, t_end)
    return save_figure(fig, path)


def _value_map(ax, inst: Instance, values: np.ndarray, title: str, vmax: float | None = None,
               cmap: str = "viridis") -> None:
    """The graph with every vertex coloured by ``values`` (nan: grey) and a colour bar."""
    import matplotlib.pyplot as plt

    _graph(ax, inst)
    vals = np.asarray(values, dtype=float)
    top = vmax if vmax is not None else (float(np.nanmax(vals)) if np.isfinite(vals).any() else 1.0)
    sc = ax.scatter(inst.xy[:, 0], inst.xy[:, 1], c=np.where(np.isfinite(vals), vals, np.nan), s=180,
                    cmap=plt.get_cmap(cmap).with_extremes(bad="0.8"), vmin=0, vmax=top or 1.0, edgecolor="0.3",
                    zorder=3, plotnonfinite=True)
    for k, vid in enumerate(inst.ids):
        ax.annotate(str(vid), inst.xy[k], fontsize=6, ha="center", va="center", zorder=4, color="white")
    ax.set_title(title, fontsize=9)
    plt.colorbar(sc, ax=ax, fraction=0.04, pad=0.02)


def save_markov_maps(path: str | Path, inst: Instance, observed_visits: np.ndarray, predicted_visits: np.ndarray,
                     observed_detection: np.ndarray, predicted_detection: np.ndarray) -> Path:
    """A Markov run: observed visit frequency (visits per sim s) beside the chains' predicted one,
    and the observed detection rate (detected / events per vertex) beside the predicted one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 9.5))
    vmax = float(np.nanmax(np.r_[observed_visits, predicted_visits])) if len(observed_visits) else 1.0
    _value_map(axes[0, 0], inst, observed_visits, "observed visit frequency (visits / sim s)", vmax)
    _value_map(axes[0, 1], inst, predicted_visits, "predicted visit frequency (stationary chains)", vmax)
    _value_map(axes[1, 0], inst, observed_detection, "observed detection rate (detected / events)", 1.0, "RdYlGn")
    _value_map(axes[1, 1], inst, predicted_detection, "predicted detection probability", 1.0, "RdYlGn")
    return save_figure(fig, path)


def predicted_visit_rates(inst: Instance, chains: list[tuple[list[int], np.ndarray]]) -> np.ndarray:
    """Long-run visits per unit time at each vertex: for a chain with stationary distribution pi and
    step times l_ij (1 for a stay), pi_j / sum_i pi_i sum_j P_ij l_ij (renewal-reward), summed over robots."""
    out = np.zeros(inst.n)
    L = inst.length_matrix
    for vs, P in chains:
        P = np.asarray(P, dtype=float)
        w, V = np.linalg.eig(P.T)
        pi = np.real(V[:, np.argmin(np.abs(w - 1))])
        pi = pi / pi.sum()
        Ls = np.where(np.eye(len(vs), dtype=bool), 1.0, L[np.ix_(vs, vs)])
        step = float(pi @ np.sum(P * np.where(P > 0, Ls, 0.0), axis=1))
        out[vs] += pi / step
    return out


def save_partition_figure(path: str | Path, inst: Instance, partition: dict[int, list[int]]) -> Path:
    """The robots' vertex sets on the graph, one colour per robot (thesis figure 4.6); vertex
    size shows phi psi."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 6))
    _graph(ax, inst)
    cmap = plt.get_cmap("tab10")
    w = inst.phi * inst.psi
    size = 80 + 400 * (w / w.max() if w.max() > 0 else w)
    for r, vs in sorted(partition.items()):
        ax.scatter(inst.xy[vs, 0], inst.xy[vs, 1], s=size[vs], color=cmap(r % 10), alpha=0.7, zorder=3,
                   label=f"robot {r} ({len(vs)})")
    ax.legend(fontsize=8)
    ax.set_title("partition (size: phi psi)")
    return save_figure(fig, path)


def save_online_figure(path: str | Path, inst: Instance, params: list[dict], change_at: float | None = None,
                       t_end: float | None = None) -> Path:
    """Online estimation over time: every vertex's published psi (relative to the instance's) and
    duration scale, as steps from each ``params`` publication (the monitor's ``status`` events);
    a dashed line marks when the truth changed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharex=True)
    times = [0.0] + [float(p["time"]) for p in params]
    end = max(times[-1], float(t_end or 0.0)) or 1.0
    for k, vid in enumerate(inst.ids):
        base = float(inst.psi[k])
        psi = [1.0] + [float(p.get("psi", {}).get(str(vid), base)) / base if base > 0 else 1.0 for p in params]
        scale = [1.0] + [float((p.get("duration_scale") or {}).get(str(vid), 1.0)) for p in params]
        axes[0].step(times + [end], psi + psi[-1:], where="post", lw=1)
        axes[1].step(times + [end], scale + scale[-1:], where="post", lw=1)
    for ax, title in zip(axes, ("published psi / instance psi", "published duration scale")):
        if change_at:
            ax.axvline(change_at, color="0.3", ls="--", lw=1)
        ax.set_title(title + " (one line per vertex)")
        ax.set_xlabel("simulated time")
    return save_figure(fig, path)
