"""A picture of an episode: arena, obstacles, floor patches, light and the trajectory coloured
by the active behaviour (the colours of :data:`pfsm.render.fsm.BEHAVIOR_COLORS`)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pfsm.errors import SimulationError
from pfsm.grammar import BEHAVIORS
from pfsm.render.fsm import BEHAVIOR_COLORS
from pfsm.sim.episode import EpisodeResult

__all__ = ["draw_episodes", "save_picture"]


def draw_episodes(episodes: Sequence[EpisodeResult], *, title: str | None = None):
    """A matplotlib figure: one panel per episode (at most 9), each with its arena."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Rectangle, Wedge

    episodes = [e for e in episodes if e.trajectory is not None][:9]
    if not episodes:
        raise SimulationError("no recorded trajectory to draw (run the episodes with record=True)")
    n = len(episodes)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for i, (ax, ep) in enumerate(zip(axes.flat, episodes)):
        arena = ep.world.arena
        ax.add_patch(Rectangle((0, 0), arena.width, arena.height, facecolor="#d9d9d9",
                               edgecolor="black", lw=2))
        for d in arena.black_patches:
            ax.add_patch(Circle((d.x, d.y), d.r, facecolor="black"))
        w = arena.white_zone
        ax.add_patch(Wedge((w.x, w.y), w.r, 180, 270, facecolor="white", edgecolor="#999999"))
        for d in arena.obstacles:
            ax.add_patch(Circle((d.x, d.y), d.r, facecolor="#8c564b", edgecolor="black"))
        lx, ly = arena.light
        ax.plot([lx], [ly], marker="*", ms=14, color="gold", mec="black", clip_on=False)
        t = ep.trajectory
        pts = np.column_stack([t.x_m, t.y_m])
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        colors = [BEHAVIOR_COLORS.get(int(b), "red") for b in t.behavior]
        ax.add_collection(LineCollection(segs, colors=colors, linewidths=1.6))
        s = ep.world.start
        ax.plot([s.x_m], [s.y_m], "o", color="green", ms=6)
        ax.plot([t.x_m[-1]], [t.y_m[-1]], "s", color="red", ms=5)
        done = "task done" if ep.completed else "not done"
        ax.set_title(f"episode {i}: cost {ep.cost:.3f}, {done}", fontsize=9)
        margin = 0.3
        ax.set_xlim(-0.05, arena.width + margin)
        ax.set_ylim(-0.05, arena.height + margin)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    handles = [Line2D([0], [0], color=BEHAVIOR_COLORS[b], lw=2, label=BEHAVIORS[b].short)
               for b in BEHAVIORS.ids if b in BEHAVIOR_COLORS]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles))
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96 if title else 1))
    return fig


def save_picture(episodes: Sequence[EpisodeResult], path: str | Path, *,
                 title: str | None = None) -> Path:
    """Draw :func:`draw_episodes` and save it (format by suffix: png, svg, pdf)."""
    import matplotlib.pyplot as plt

    p = Path(path)
    if p.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise SimulationError(f"picture {str(p)!r}: suffix must be .png, .svg or .pdf")
    fig = draw_episodes(episodes, title=title)
    try:
        fig.savefig(p, dpi=110)
    except OSError as exc:
        raise SimulationError(f"cannot write picture {str(p)!r}: {exc}") from None
    finally:
        plt.close(fig)
    return p
