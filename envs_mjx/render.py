"""Top-down picture of a task, drawn from its layout and its compiled model geometry.

`python -m envs_mjx.render antpush out.png` writes the picture; `draw_layout(ax, name)`
draws the same map on a given matplotlib Axes (notebooks overlay trajectories on it).
Walls and platforms are the model's (fused) boxes, so the picture checks the builder,
not only the grid: grey = wall (label: top z), tan = AntFall platform (top z = 4),
hatched = chasm, red = movable block at its start, dotted = grid cells.
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches as mpatches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402

from envs_mjx.layouts import CHASM, S, cells, get_layout  # noqa: E402
from envs_mjx.mjcf import PhysicsConfig, build_model  # noqa: E402


def _rect(ax, x: float, y: float, hx: float, hy: float, **style) -> None:
    """Axis-aligned rectangle centred at (x, y) with half sizes (hx, hy)."""
    ax.add_patch(mpatches.Rectangle((x - hx, y - hy), 2 * hx, 2 * hy, **style))


def draw_layout(ax, name: str) -> None:
    """Draw task `name` (walls, platforms, chasm, block, start, goals) onto `ax`."""
    layout = get_layout(name)
    model = build_model(layout, PhysicsConfig())
    for i, j in cells(layout.grid):
        x, y = layout.cell_centre(i, j)
        _rect(ax, x, y, S / 2, S / 2, fill=False, ls=":", lw=0.5, ec="0.6")
        if layout.grid[i][j] == CHASM:
            _rect(ax, x, y, S / 2, S / 2, fc="white", ec="k", hatch="xx", lw=0.5)
            ax.text(x, y, "chasm", ha="center", va="center", fontsize=7)
    for g in range(model.ngeom):
        gname = model.geom(g).name
        (x, y, z), (hx, hy, hz) = model.geom_pos[g], model.geom_size[g]
        if gname.startswith("platform"):
            _rect(ax, x, y, hx, hy, fc="#e6d3a3", ec="#8a6d3b", lw=1.0, zorder=0)
            ax.text(x - hx + 0.5, y - hy + 0.5, f"platform top {z + hz:g}", fontsize=6)
        elif gname.startswith("wall"):
            _rect(ax, x, y, hx, hy, fc="0.45", ec="k", lw=1.2, alpha=0.9)
            ax.text(x, y, f"top {z + hz:g}", ha="center", va="center", fontsize=6, color="w")
        elif gname.startswith("block"):
            bx, by, bz = model.body_pos[model.geom_bodyid[g]]
            _rect(ax, bx, by, hx, hy, fc="#d62728", ec="k", alpha=0.8)
            ax.text(bx, by, f"block\ntop {bz + hz:g}", ha="center", va="center", fontsize=7)
    lo, hi = layout.train_goal_low, layout.train_goal_high
    if lo != hi:
        ax.add_patch(mpatches.Rectangle(lo[:2], hi[0] - lo[0], hi[1] - lo[1], fill=False,
                                        ec="tab:blue", ls="--", lw=1.2, label="training goals"))
    ax.plot(0, 0, "o", color="tab:green", ms=8, label="start (0, 0)")
    eg = layout.eval_goal
    ax.plot(eg[0], eg[1], "*", color="gold", mec="k", ms=16,
            label=f"eval goal {tuple(float(v) for v in eg)}")
    low, high = layout.world_low, layout.world_high
    pad = S * 0.75
    ax.set_xlim(low[0] - pad, high[0] + pad)
    ax.set_ylim(low[1] - pad, high[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"{name}: {_summary(model)}", fontsize=9)
    ax.legend(loc="upper right", fontsize=6, framealpha=0.8)


def _summary(model: mujoco.MjModel) -> str:
    """One-line geometry summary for the title."""
    names = [model.geom(g).name for g in range(model.ngeom)]
    n_wall = sum(n.startswith("wall") for n in names)
    n_plat = sum(n.startswith("platform") for n in names)
    torso_z = model.body("torso").pos[2]
    return f"{n_wall} wall boxes, {n_plat} platforms, torso start z={torso_z:g}"


def main(argv: list[str]) -> None:
    """CLI: render NAME OUT.png."""
    if len(argv) != 2:
        raise SystemExit("usage: python -m envs_mjx.render NAME OUT.png")
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_layout(ax, argv[0])
    fig.tight_layout()
    fig.savefig(argv[1], dpi=120)


if __name__ == "__main__":
    main(sys.argv[1:])
