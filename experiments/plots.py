"""PNG figures for the report, drawn with matplotlib's object API (no pyplot, no display needed).

Every figure has a title, axis labels with units and a legend outside the axes (a legend inside
covers data: error bars, the ends of curves); values are plotted in the units the labels say
(kbit/s, dBm, s, m).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import NullLocator

from experiments.stats import FAILED_MARK, Estimate
from experiments.store import atomic_write_bytes

DPI = 110
CONTROLLER_COLORS = {"swarmcontrol": "tab:red", "best_response": "tab:blue", "no_control": "tab:gray",
                     "jotp": "tab:green", "rl": "tab:purple"}


LINE_STYLES = {"jotp": "--", "best_response": "-", "no_control": ":", "rl": "-."}


def style_for(name: str) -> str:
    """Dashed JOTP etc., so identical curves (JOTP on top of SwarmControl) stay visible."""
    return LINE_STYLES.get(name.split(" ")[0], "-")


def color_for(name: str, index: int) -> str:
    base = name.split(" ")[0]
    return CONTROLLER_COLORS.get(base, f"C{index % 10}")


def _labelled_artists(axes: Sequence) -> dict[str, object]:
    """Label -> the first artist drawn with it, over ``axes`` (one legend entry per label)."""
    handles: dict[str, object] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, handle)
    return handles


def legend_outside(fig: Figure, axes: Sequence | None = None, title: str | None = None, fontsize: float = 8,
                   ncols: int = 1, loc: str = "outside right upper") -> None:
    """One legend for ``axes`` (default: all of the figure's), outside every axes (``loc``: a constrained
    layout's "outside ..." place, right of the figure by default)."""
    handles = _labelled_artists(fig.axes if axes is None else axes)
    if handles:
        fig.legend(list(handles.values()), list(handles), loc=loc, title=title,
                   fontsize=fontsize, title_fontsize=fontsize, ncols=ncols)


def legend_beside(ax, sources: Sequence | None = None, fontsize: float = 7, ncols: int = 1) -> None:
    """A legend of ``sources``' artists (default: ``ax``'s) just right of ``ax``, outside it (for a row of
    panels whose series differ from the other rows')."""
    handles = _labelled_artists([ax] if sources is None else sources)
    if handles:
        ax.legend(list(handles.values()), list(handles), fontsize=fontsize, ncols=ncols, loc="upper left",
                  bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)


def _series_names(panels: Mapping[str, Mapping[str, object]]) -> list[str]:
    """Series names over every panel, first seen first: one colour per name across the panels."""
    return list(dict.fromkeys(name for series in panels.values() for name in series))


def save(fig: Figure, path: Path) -> Path:
    """Render ``fig`` to PNG and write it atomically."""
    import io

    FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, bbox_inches="tight")
    atomic_write_bytes(path, buffer.getvalue())
    return path


def grouped_bars(path: Path, title: str, groups: Sequence[str], series: Mapping[str, Sequence[Estimate]],
                 ylabel: str, scale: float = 1.0) -> Path:
    """One group of bars per scenario, one bar per scheme, whiskers from each estimate's interval (which
    need not be symmetric: a bootstrap interval within the quantity's bounds); a cell with no finished
    run has no bar but the `FAILED_MARK` (Fig. 7 / Fig. 12 style)."""
    fig = Figure(figsize=(max(6.0, 1.3 * len(groups) + 2.5), 4.6), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    names = list(series)
    width = 0.8 / max(1, len(names))
    x = np.arange(len(groups))
    for i, name in enumerate(names):
        est = series[name]
        means = np.array([e.mean / scale for e in est])
        below = np.array([(e.mean - e.low) / scale if np.isfinite(e.low) else 0.0 for e in est])
        above = np.array([(e.high - e.mean) / scale if np.isfinite(e.high) else 0.0 for e in est])
        at = x + (i - (len(names) - 1) / 2) * width
        ax.bar(at, np.nan_to_num(means), width, yerr=np.vstack([np.maximum(below, 0.0), np.maximum(above, 0.0)]),
               capsize=3, label=name, color=color_for(name, i), edgecolor="black", linewidth=0.5)
        for xi, e in zip(at, est, strict=True):
            if e.n == 0:
                ax.annotate(FAILED_MARK, (xi, 0.0), xytext=(0, 3), textcoords="offset points", rotation=90,
                            ha="center", va="bottom", fontsize=7, color="black")
    ax.set_xticks(x, groups)
    ax.set_xlabel("scenario")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    legend_outside(fig, title="scheme", ncols=min(len(names), 5), loc="outside lower center")  # clear of the title
    return save(fig, path)


def time_series_grid(path: Path, title: str, panels: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]],
                     xlabel: str, ylabel: str | Mapping[str, str], scale: float = 1.0,
                     vlines: Mapping[str, float] | None = None, ncols: int = 3) -> Path:
    """One panel per key of ``panels``, one line per series ``name -> (t, y)``; ``ylabel`` per panel or shared."""
    keys = list(panels)
    ncols = max(1, min(ncols, len(keys)))
    nrows = int(np.ceil(len(keys) / ncols))
    fig = Figure(figsize=(4.6 * ncols + 1.6, 3.2 * nrows + 0.6), layout="constrained")
    names = _series_names(panels)
    for k, key in enumerate(keys):
        ax = fig.add_subplot(nrows, ncols, k + 1)
        for name, (t, y) in panels[key].items():
            ax.plot(t, np.asarray(y) / scale, label=name, color=color_for(name, names.index(name)), linewidth=1.4,
                    linestyle=style_for(name))
        for label, at in (vlines or {}).items():
            ax.axvline(at, color="black", linestyle="--", linewidth=0.8, label=label)
        ax.set_title(key, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel if isinstance(ylabel, str) else ylabel[key])
        ax.grid(alpha=0.3)
    legend_outside(fig)
    fig.suptitle(title)
    return save(fig, path)


def node_bars(path: Path, title: str, nodes: Sequence[str], panels: Mapping[str, Mapping[str, Sequence[float]]],
              ylabels: Mapping[str, str]) -> Path:
    """Stacked panels of per-node bars, one bar colour per condition (Fig. 9 style)."""
    fig = Figure(figsize=(max(6.0, 0.8 * len(nodes) + 3), 3.0 * len(panels) + 0.5), layout="constrained")
    x = np.arange(len(nodes))
    for p, (panel, series) in enumerate(panels.items()):
        ax = fig.add_subplot(len(panels), 1, p + 1)
        width = 0.8 / max(1, len(series))
        for i, (name, values) in enumerate(series.items()):
            ax.bar(x + (i - (len(series) - 1) / 2) * width, values, width, label=name, color=f"C{i}",
                   edgecolor="black", linewidth=0.5)
        ax.set_xticks(x, nodes)
        ax.set_xlabel("node")
        ax.set_ylabel(ylabels[panel])
        ax.set_title(panel, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(title)
    return save(fig, path)


def trajectories(path: Path, title: str, panels: Mapping[str, dict],
                 throughput: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None) -> Path:
    """Per run (one row each): top-down (x, y) paths, altitude over time, throughput over time (Fig. 11).

    Each panel is a run's ``detail``: ``positions_m`` (T+1, N, 3), ``time_s``, ``node_ids``,
    ``roles``, ``bounds_m``, ``final_paths``; ``throughput`` maps the same keys to (t_s, bit/s).
    """
    keys = list(panels)
    ncols = 3 if throughput else 2
    fig = Figure(figsize=(4.8 * ncols + 1.8, 4.4 * len(keys) + 0.8), layout="constrained")
    for k, key in enumerate(keys):
        detail = panels[key]
        pos = np.asarray(detail["positions_m"], dtype=float)
        t = np.concatenate([[0.0], np.asarray(detail["time_s"], dtype=float)])
        top = fig.add_subplot(len(keys), ncols, k * ncols + 1)
        alt = fig.add_subplot(len(keys), ncols, k * ncols + 2)
        for i, node in enumerate(detail["node_ids"]):
            color = f"C{i % 10}"
            label = f"{node} ({detail['roles'][i]})"
            top.plot(pos[:, i, 0], pos[:, i, 1], color=color, linewidth=1.2)
            top.plot(pos[0, i, 0], pos[0, i, 1], "o", color=color, markerfacecolor="white")
            top.plot(pos[-1, i, 0], pos[-1, i, 1], "s", color=color)
            alt.plot(t, pos[:, i, 2], color=color, linewidth=1.2, label=label)
        for s, route in enumerate(detail.get("final_paths") or []):
            if route:
                top.plot(pos[-1, route, 0], pos[-1, route, 1], linestyle=":", color="black", linewidth=1.0,
                         label="final routes" if s == 0 else None)
        lo, hi = detail["bounds_m"]
        top.set_xlim(lo[0], hi[0])
        top.set_ylim(lo[1], hi[1])
        top.set_aspect("equal")
        top.set_xlabel("x (m)")
        top.set_ylabel("y (m)")
        top.set_title(f"{key}: top view (○ start, ■ end)", fontsize=10)
        top.grid(alpha=0.3)
        alt.set_xlabel("time (s)")
        alt.set_ylabel("altitude (m)")
        alt.set_title(f"{key}: altitude", fontsize=10)
        alt.grid(alpha=0.3)
        row = [alt, top]
        if throughput and key in throughput:
            ax = fig.add_subplot(len(keys), ncols, k * ncols + 3)
            ts, bps = throughput[key]
            ax.plot(ts, np.asarray(bps) / 1e3, color="black", linewidth=1.2, label="network throughput")
            ax.set_xlabel("time (s)")
            ax.set_ylabel("network throughput (kbit/s)")
            ax.set_title(f"{key}: throughput", fontsize=10)
            ax.grid(alpha=0.3)
            row.append(ax)
        legend_beside(row[-1], row)  # the row's nodes, routes and throughput right of the row
    fig.suptitle(title)
    return save(fig, path)


def scaling(path: Path, title: str, panels: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]],
            ylabels: Mapping[str, str], log_y: Sequence[str] = ()) -> Path:
    """Metrics versus swarm size, one line per scheme, log-scaled x."""
    fig = Figure(figsize=(5.0 * len(panels) + 1.6, 4.0), layout="constrained")
    names = _series_names(panels)
    for p, (panel, series) in enumerate(panels.items()):
        ax = fig.add_subplot(1, len(panels), p + 1)
        for name, (n, y) in series.items():
            ax.plot(n, y, marker="o", label=name, color=color_for(name, names.index(name)), linestyle=style_for(name))
        ax.set_xscale("log")
        sizes = sorted({int(v) for _, (n, _) in series.items() for v in n})
        ax.set_xticks(sizes, [str(v) for v in sizes])
        ax.xaxis.set_minor_locator(NullLocator())  # only the sizes that ran
        if panel in log_y:
            ax.set_yscale("log")
        ax.set_xlabel("swarm size (drones)")
        ax.set_ylabel(ylabels[panel])
        ax.set_title(panel, fontsize=10)
        ax.grid(alpha=0.3, which="both")
    legend_outside(fig)
    fig.suptitle(title)
    return save(fig, path)


def scheme_panels(path: Path, title: str, panels: Mapping[str, Mapping[str, Estimate]],
                  references: Mapping[str, float | None], ylabel: str, reference_label: str = "true-world reference",
                  ncols: int = 3) -> Path:
    """One panel per scenario: a bar per scheme with whiskers from its interval, and the scenario's
    reference (where it has one) as a dashed line across the panel. Scheme names label the bars; the
    legend (the reference line) sits below the panels, outside them."""
    keys = list(panels)
    ncols = max(1, min(ncols, len(keys)))
    nrows = int(np.ceil(len(keys) / ncols))
    fig = Figure(figsize=(4.2 * ncols + 0.8, 3.6 * nrows + 1.0), layout="constrained")
    names = _series_names(panels)
    for k, key in enumerate(keys):
        ax = fig.add_subplot(nrows, ncols, k + 1)
        series = panels[key]
        x = np.arange(len(series))
        for i, (name, e) in enumerate(series.items()):
            mean = e.mean if np.isfinite(e.mean) else 0.0
            err = [[max(mean - e.low, 0.0) if np.isfinite(e.low) else 0.0],
                   [max(e.high - mean, 0.0) if np.isfinite(e.high) else 0.0]]
            ax.bar(x[i], mean, 0.7, yerr=err, capsize=4, color=color_for(name, names.index(name)),
                   edgecolor="black", linewidth=0.5)
            if e.n == 0 or not np.isfinite(e.mean):
                ax.annotate(FAILED_MARK if e.n == 0 else "n/a", (x[i], 0.0), xytext=(0, 3), textcoords="offset points",
                            rotation=90, ha="center", va="bottom", fontsize=7)
        ref = references.get(key)
        if ref is not None and np.isfinite(ref):
            ax.axhline(ref, color="black", linestyle="--", linewidth=1.2, label=reference_label)
        ax.axhline(0.0, color="black", linewidth=0.6)
        ax.set_xticks(x, list(series), rotation=25, ha="right", fontsize=8)
        ax.set_title(key, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
    legend_outside(fig, loc="outside lower center")
    fig.suptitle(title)
    return save(fig, path)
