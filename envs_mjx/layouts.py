"""The SPEC (section 2) maze grids and per-task data, as plain Python/numpy values.

Cell codes: 1 wall, 0 free, 'r' start (free), 'M' movable block (free under the
block), -1 chasm (AntFall: no platform). Grid cell (i, j) sits at world
(j*S - x0, i*S - y0) with (x0, y0) the 'r' cell times S, so the ant starts at (0, 0).
"""

from __future__ import annotations

import dataclasses

import numpy as np

S = 8.0  # maze scale: side of one grid cell
WALL_HEIGHT = 0.5 * S  # a wall cell is an S x S x 4 box
WALL, FREE, START, MOVABLE, CHASM = 1, 0, "r", "M", -1

ANTMAZE_GRID = (
    (1, 1, 1, 1, 1),
    (1, "r", 0, 0, 1),
    (1, 1, 1, 0, 1),
    (1, 0, 0, 0, 1),
    (1, 1, 1, 1, 1),
)
ANTPUSH_GRID = (
    (1, 1, 1, 1, 1),
    (1, 0, "r", 1, 1),
    (1, 0, "M", 0, 1),
    (1, 1, 0, 1, 1),
    (1, 1, 1, 1, 1),
)
ANTFALL_GRID = (
    (1, 1, 1, 1),
    (1, "r", 0, 1),
    (1, 0, "M", 1),
    (1, -1, -1, 1),
    (1, 0, 0, 1),
    (1, 1, 1, 1),
)


@dataclasses.dataclass(frozen=True)
class Block:
    """A movable block (SPEC 2): slide axes, their ranges (None = unlimited), mass, shrink."""

    cell: tuple[int, int]
    slide_ranges: dict[str, tuple[float, float] | None]  # axis 'x'/'y'/'z' -> range
    mass: float
    shrink: float  # fraction of a cell the block's horizontal half sizes keep


@dataclasses.dataclass(frozen=True)
class Layout:
    """One task: its grid, elevation, blocks and goal data (SPEC 2)."""

    name: str
    grid: tuple[tuple, ...]
    elevated: bool  # AntFall: platforms of height WALL_HEIGHT under every non-chasm cell
    blocks: tuple[Block, ...]
    goal_dims: int
    eval_goal: tuple[float, ...]
    train_goal_low: tuple[float, ...]  # training goals uniform in [low, high]
    train_goal_high: tuple[float, ...]  # (low == high: fixed goal)
    world_low: tuple[float, ...]  # box holding all reachable space, in goal dims
    world_high: tuple[float, ...]

    @property
    def height_offset(self) -> float:
        """Height of the platforms the ant stands on (0, or 4 for AntFall)."""
        return WALL_HEIGHT if self.elevated else 0.0

    @property
    def start_cell(self) -> tuple[int, int]:
        """(i, j) of the 'r' cell."""
        return next(c for c in cells(self.grid) if self.grid[c[0]][c[1]] == START)

    def cell_centre(self, i: int, j: int) -> np.ndarray:
        """World (x, y) of grid cell (i, j)."""
        i0, j0 = self.start_cell
        return np.array([(j - j0) * S, (i - i0) * S])

    def cells_of(self, *codes) -> list[tuple[int, int]]:
        """All (i, j) whose code is one of `codes` ('r' and 'M' count as FREE too)."""
        out = []
        for i, j in cells(self.grid):
            code = self.grid[i][j]
            if code in codes or (FREE in codes and code in (START, MOVABLE)):
                out.append((i, j))
        return out


def cells(grid: tuple[tuple, ...]) -> list[tuple[int, int]]:
    """All (i, j) indices of a grid, row-major."""
    return [(i, j) for i in range(len(grid)) for j in range(len(grid[0]))]


ANTMAZE = Layout(
    name="antmaze",
    grid=ANTMAZE_GRID,
    elevated=False,
    blocks=(),
    goal_dims=2,
    eval_goal=(0.0, 16.0),
    train_goal_low=(-4.0, -4.0),
    train_goal_high=(20.0, 20.0),
    world_low=(-4.0, -4.0),
    world_high=(20.0, 20.0),
)
ANTPUSH = Layout(
    name="antpush",
    grid=ANTPUSH_GRID,
    elevated=False,
    blocks=(Block(cell=(2, 2), slide_ranges={"x": None, "y": None}, mass=0.0002, shrink=1.0),),
    goal_dims=2,
    eval_goal=(0.0, 19.0),
    train_goal_low=(0.0, 19.0),
    train_goal_high=(0.0, 19.0),
    world_low=(-12.0, -4.0),
    world_high=(12.0, 20.0),
)
# AntFall block z range: SPEC [-4, 0]; the upper limit is raised to 0.1 because under a
# margin on every geom the resting block sat ~0.02 above z=0 and the limit jammed it, and
# at [-4, 0] the scripted drag still hangs it on the far edge (envs_mjx/README.md).
ANTFALL_BLOCK_Z_RANGE = (-WALL_HEIGHT, 0.1)
ANTFALL = Layout(
    name="antfall",
    grid=ANTFALL_GRID,
    elevated=True,
    blocks=(
        Block(
            cell=(2, 2),
            slide_ranges={"y": (-S, S), "z": ANTFALL_BLOCK_Z_RANGE},
            mass=0.001,
            shrink=0.99,
        ),
    ),
    goal_dims=3,
    eval_goal=(0.0, 27.0, 4.5),
    train_goal_low=(0.0, 27.0, 4.5),
    train_goal_high=(0.0, 27.0, 4.5),
    world_low=(-4.0, -4.0, 0.0),
    world_high=(12.0, 28.0, 2 * WALL_HEIGHT),
)

LAYOUTS: dict[str, Layout] = {lay.name: lay for lay in (ANTMAZE, ANTPUSH, ANTFALL)}


def get_layout(name: str) -> Layout:
    """The Layout called `name`; ValueError naming the valid ones otherwise."""
    if name not in LAYOUTS:
        raise ValueError(f"unknown layout {name!r}; valid: {sorted(LAYOUTS)}")
    return LAYOUTS[name]
