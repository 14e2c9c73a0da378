"""Drawing the swarm: a top-down and a side view with obstacles, links coloured by SINR and routes.

``rgb_array`` draws on a figure with its own Agg canvas (no pyplot, no display, and the user's
matplotlib backend untouched); ``human`` shows the same drawing in a pyplot window where a display
exists.
"""

from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from swarm_env.environment.snapshot import Snapshot
from swarm_env.scenario import Scenario

ROLE_COLOURS = {"source": "tab:green", "relay": "tab:blue", "destination": "tab:red", "ground": "tab:brown"}
SESSION_COLOURS = ("tab:orange", "tab:purple", "tab:cyan", "tab:olive", "tab:pink", "tab:gray")
SINR_RANGE_DB = (0.0, 30.0)
FIGSIZE_IN = (10.0, 4.6)
DPI = 80


def _links(snap: Snapshot) -> tuple[np.ndarray, np.ndarray]:
    """Links that carried traffic this period, as (L, 2) index pairs with their SINR in dB."""
    pairs = []
    for s in range(snap.routes.shape[0]):
        for i, k in enumerate(snap.routes[s]):
            if k >= 0 and snap.forwarded_bps[s, i] > 0:
                pairs.append((i, int(k)))
    pairs = sorted(set(pairs))
    if not pairs:
        return np.zeros((0, 2), dtype=int), np.zeros(0)
    arr = np.array(pairs, dtype=int)
    with np.errstate(divide="ignore"):
        sinr_db = 10 * np.log10(np.maximum(snap.sinr[arr[:, 0], arr[:, 1]], 1e-30))
    return arr, sinr_db


def draw(scenario: Scenario, snap: Snapshot, fig: Figure | None = None) -> Figure:
    if fig is None:
        fig = Figure(figsize=FIGSIZE_IN, dpi=DPI)
        FigureCanvasAgg(fig)
    fig.clear()
    top, side = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.3, 1.0]})
    lo, hi = np.asarray(scenario.bounds.min_m), np.asarray(scenario.bounds.max_m)
    links, sinr_db = _links(snap)
    cmap = matplotlib.colormaps["viridis"]
    norm = matplotlib.colors.Normalize(*SINR_RANGE_DB)
    for ax, (a, b), label in ((top, (0, 1), "y [m]"), (side, (0, 2), "z [m]")):
        ax.set_xlim(lo[a], hi[a])
        ax.set_ylim(lo[b], hi[b])
        ax.set_aspect("equal" if ax is top else "auto", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel(label)
        for ob in scenario.obstacles:
            ax.add_patch(Rectangle((ob.min_m[a], ob.min_m[b]), ob.max_m[a] - ob.min_m[a], ob.max_m[b] - ob.min_m[b],
                                   color="0.6", alpha=0.5, lw=0))
        for s, path in enumerate(snap.paths):
            if path:
                pts = snap.positions_m[list(path)]
                ax.plot(pts[:, a], pts[:, b], color=SESSION_COLOURS[s % len(SESSION_COLOURS)], lw=6, alpha=0.35,
                        label=f"route {snap.session_ids[s]}" if ax is top else None)
        if len(links):
            segs = np.stack([snap.positions_m[links[:, 0]][:, [a, b]], snap.positions_m[links[:, 1]][:, [a, b]]], 1)
            ax.add_collection(LineCollection(segs, colors=cmap(norm(sinr_db)), linewidths=1.8))
        colours = [ROLE_COLOURS[n.role] for n in scenario.nodes]
        ax.scatter(snap.positions_m[:, a], snap.positions_m[:, b], c=colours, s=40, zorder=3, edgecolors="k")
        if ax is top:
            for i, nid in enumerate(snap.node_ids):
                ax.annotate(nid, snap.positions_m[i, [a, b]], fontsize=7, xytext=(3, 3), textcoords="offset points")
    top.set_title(f"{scenario.name} — top view, t = {snap.time_s:.1f} s")
    side.set_title(f"side view — throughput {snap.total_throughput_bps / 1e3:.1f} kbit/s")
    for role, colour in ROLE_COLOURS.items():
        if any(n.role == role for n in scenario.nodes):
            top.scatter([], [], c=colour, s=30, edgecolors="k", label=role)
    # the legend sits under the axes, where it covers no node, link or label
    handles, labels = top.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=max(1, len(labels)), fontsize=7, frameon=False)
    mappable = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(mappable, ax=side, label="link SINR [dB]", fraction=0.05)
    fig.tight_layout(rect=(0.0, 0.07, 1.0, 1.0))
    return fig


def render_rgb(scenario: Scenario, snap: Snapshot, fig: Figure | None = None) -> np.ndarray:
    """(H, W, 3) uint8 image of the current state."""
    fig = draw(scenario, snap, fig)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
