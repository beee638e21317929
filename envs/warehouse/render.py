"""Top-down pictures of the warehouse (matplotlib, Agg backend; imported only when drawing)."""

from __future__ import annotations

import numpy as np

from envs.warehouse.layout import IDLE, ITEM, STATION

AGV_COLOUR, PICKER_COLOUR = "tab:blue", "tab:red"


def worker_positions(core) -> np.ndarray:
    """``[W, 2]`` exact worker coordinates: moving workers are placed along their current edge."""
    xy = core.layout.xy
    pos = xy[core.node].copy()
    moving = np.flatnonzero(core.target >= 0)
    if moving.size:
        u, t = core.node[moving], core.target[moving]
        nxt = core.next_hop[u, t].astype(np.int64)
        d_u = core.dist[u, t].astype(np.float64)
        d_n = core.dist[nxt, t].astype(np.float64)
        edge = np.maximum(d_u - d_n, 1.0)
        frac = np.clip((d_u - core.remaining[moving]) / edge, 0.0, 1.0)
        pos[moving] = xy[u] + frac[:, None] * (xy[nxt] - xy[u])
    return pos


def _draw_layout(ax, layout) -> None:
    from matplotlib.collections import PolyCollection

    xy, kind = layout.xy, layout.kind
    spec = layout.spec
    items = np.flatnonzero(kind == ITEM)
    # A rack cell behind every item location: left faces extend to -x, right faces to +x.
    face = (items // spec.bays_per_side) % 2
    x0 = np.where(face == 0, xy[items, 0] - spec.rack_depth_m, xy[items, 0])
    y0 = xy[items, 1] - spec.bay_width_m / 2
    x1, y1 = x0 + spec.rack_depth_m, y0 + spec.bay_width_m
    cells = np.stack([np.stack([x0, y0], 1), np.stack([x1, y0], 1), np.stack([x1, y1], 1), np.stack([x0, y1], 1)], 1)
    ax.add_collection(PolyCollection(cells, facecolors="0.82", edgecolors="0.65", linewidths=0.2, zorder=1))
    for u, v in layout.edges:
        if kind[u] != ITEM or kind[v] != ITEM:
            ax.plot(xy[[u, v], 0], xy[[u, v], 1], c="0.88", lw=0.5, zorder=0)
    st = kind == STATION
    ax.scatter(xy[st, 0], xy[st, 1], s=60, c="tab:green", marker="s", label="packing station")
    idle = kind == IDLE
    if idle.any():
        ax.scatter(xy[idle, 0], xy[idle, 1], s=30, c="tab:gray", marker="D", label="idle spot")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xticks([])
    ax.set_yticks([])


def draw_state(ax, core, state: dict | None = None) -> None:
    """Draw the layout, the workers and lines to their targets on ``ax``."""
    lay = core.layout
    _draw_layout(ax, lay)
    if state is None:
        state = {
            "xy": worker_positions(core),
            "target": core.target_locations(),
            "moving": core.target >= 0,
            "time_s": np.array(core.time_s),
        }
    pos, tgt = state["xy"], state["target"]
    V = core.V
    for i in range(core.W):
        if state["moving"][i]:
            colour = AGV_COLOUR if i < V else PICKER_COLOUR
            ax.plot([pos[i, 0], lay.xy[tgt[i], 0]], [pos[i, 1], lay.xy[tgt[i], 1]], c=colour, lw=0.8, alpha=0.6)
    ax.scatter(pos[:V, 0], pos[:V, 1], s=40, c=AGV_COLOUR, marker="^", label="AGV", zorder=3)
    ax.scatter(pos[V:, 0], pos[V:, 1], s=40, c=PICKER_COLOUR, marker="o", label="picker", zorder=3)
    ax.set_title(f"t = {float(state['time_s']):.0f} s")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=4, fontsize=7, frameon=False)


def render_rgb(core) -> np.ndarray:
    """``[H, W, 3]`` uint8 top-down picture of the current state."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w, h = core.layout.xy.max(0) - core.layout.xy.min(0) + 2.0
    fig = Figure(figsize=(8, max(3.0, 8 * h / w)), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes([0.01, 0.01, 0.98, 0.92])
    draw_state(ax, core)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def draw_similarity(ax, sim: np.ndarray, title: str) -> None:
    """Heatmap of a picker x picker cosine-similarity matrix (thesis Fig. 4.7)."""
    im = ax.imshow(sim, vmin=0.0, vmax=1.0, cmap="viridis")
    n = sim.shape[0]
    ax.set_xticks(range(n))
    ax.set_yticks(range(n))
    ax.set_xlabel("picker")
    ax.set_ylabel("picker")
    ax.set_title(title)
    for i in range(n):
        for j in range(n):
            ax.text(
                j,
                i,
                f"{sim[i, j]:.2f}",
                ha="center",
                va="center",
                fontsize=6,
                color="white" if sim[i, j] < 0.6 else "black",
            )
    ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04)


def draw_episode_figure(core, snapshot: dict, sim: np.ndarray, policy: str, metrics: dict, path: str) -> None:
    """Snapshot + similarity heatmap of one episode, written to ``path`` (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14, 5.5), dpi=110)
    FigureCanvasAgg(fig)
    ax1 = fig.add_subplot(1, 2, 1)
    draw_state(ax1, core, snapshot)
    ax1.set_title(f"{policy}: workers and targets at t = {float(snapshot['time_s']):.0f} s")
    ax2 = fig.add_subplot(1, 2, 2)
    draw_similarity(ax2, sim, f"{policy}: cosine similarity of picker completion locations (per sector)")
    fig.suptitle(
        f"{policy}: picker pick rate {metrics['picker_pick_rate']:.1f} /h, "
        f"AGV pick rate {metrics['agv_pick_rate']:.1f} /h, episode {metrics['episode_time_s']:.0f} s"
    )
    fig.savefig(path)


def save_similarity_figure(sims: dict[str, np.ndarray], path: str, columns: int | None = None) -> None:
    """Similarity heatmaps side by side, e.g. ``{"PDM": ..., "FM": ...}`` (thesis Fig. 4.7), ``columns`` per row
    (default: all in one row)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cols = min(columns or len(sims), len(sims))
    rows = -(-len(sims) // cols)
    fig = Figure(figsize=(5.5 * cols, 4.8 * rows), dpi=110)
    FigureCanvasAgg(fig)
    for k, (name, sim) in enumerate(sims.items()):
        draw_similarity(fig.add_subplot(rows, cols, k + 1), sim, name)
    fig.tight_layout()
    fig.savefig(path)
