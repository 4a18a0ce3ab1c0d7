"""One MJCF builder: the HIRO ant (SPEC 1) inside a maze layout (SPEC 2).

`build_xml(layout, config)` returns an XML string; `build_model` compiles it. Every
physics setting that MJX forces us to choose (integrator, solver truncation, contact
set, frictionless walls) is a field of `PhysicsConfig`, so the SPEC-literal model can
always be rebuilt for comparison (`PhysicsConfig(integrator="rk4", contacts="hiro", ...)`).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import mujoco
import numpy as np

from envs_mjx.layouts import CHASM, WALL, WALL_HEIGHT, Block, Layout, S

ANT_Z = 0.75  # torso height above the ground the ant stands on
# HIRO's geoms carry margin 0.01, and the MuJoCo it ran (1.50) gave a pair the larger of
# its two margins: 0.01. MuJoCo >= 3 and MJX give a pair the sum (README: "Contact margins").
PAIR_MARGIN = 0.01
GEOM_MARGIN = 0.01  # every geom's margin under margins="every_geom" (the SPEC's MJCF text)
# A limited slide is soft: a shoved AntFall block overshoots its y limit of 8 by up to
# 1.75 (README: "Blocks"), so a block's reach extends this far past each slide limit.
SLIDE_OVERSHOOT = 2.0
CONTROL_DT = 0.1  # seconds per control step (SPEC 1: 5 physics steps of 0.02)
# contype/conaffinity bits: ant geoms carry ANT_BIT in contype only (no self-collision);
# static geoms (floor, wall/platform boxes) carry it in conaffinity; block k uses bit 2**(k+1).
ANT_BIT = 1
# Ant geoms that touch the world in the pruned contact set (SPEC ant geom names).
MJCF_INTEGRATORS = {"euler": "Euler", "implicitfast": "implicitfast", "rk4": "RK4"}
PRUNED_ANT_COLLIDERS = (
    "torso_geom",
    "left_ankle_geom",
    "right_ankle_geom",
    "third_ankle_geom",
    "fourth_ankle_geom",
)


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    """Physics settings of an Ant maze; defaults are the choices made for MJX (README.md).

    integrator: 'euler' | 'implicitfast' | 'rk4' (SPEC: rk4; MJX rk4 costs ~4x).
    iterations / ls_iterations: Newton solver and line-search iteration caps (10/10
      matches the converged solver in C; 4/8 flips the ant in AntPush/AntFall).
    cone: 'pyramidal' | 'elliptic' (elliptic is ~3x slower in MJX).
    eulerdamp: implicit joint damping in the Euler integrator (MuJoCo default on).
    frictionless_walls: walls (not platforms, floor or blocks) get condim 1.
    contacts: 'pruned' (torso + 4 lower legs vs floor/fused walls/blocks) or 'hiro'
      (SPEC-literal: every ant geom vs floor and one box per wall cell).
    max_contacts: keep only this many contacts per physics step, the deepest (MJX's
      `max_contact_points`); None keeps every candidate. A contact farther than its
      margin adds no force, so a cap at or above the number within margin changes
      nothing: it only shrinks the constraint rows MJX allocates (README: "Contact cap").
    substeps: physics steps per 0.1 s control step, each of 0.1 / substeps s (SPEC: 5 of
      0.02). More substeps of a cheaper integrator are the other way towards RK4.
    solimp: the default geom solimp, three numbers as MJCF writes them; None is the
      SPEC's: ".995 .995 .01" in a maze with a movable block (ant geoms included),
      ".8 .8 .01" without. Another value is a physics study, not the benchmark.
    margins: how contact margins are set (README: "Contact margins"). 'floor': margin
      PAIR_MARGIN on the floor plane only, so every floor pair has HIRO's 0.01 and every
      pair with a box (walls, platforms, blocks) has none; MJX's box colliders report a
      contact only once the geoms overlap, so a margin on a box pair makes its contact
      switch on already a margin deep and flicker (an AntFall ant standing on its
      platform hops, in contact on half its steps). 'hiro': PAIR_MARGIN / 2 on every
      geom, so every pair has HIRO's 0.01 (C MuJoCo's reference; MJX's box pairs
      flicker). 'every_geom': GEOM_MARGIN on every geom, the SPEC's MJCF text as MuJoCo 4
      and MJX compile it: pairs of 0.02, and the flicker (every run before 2026-12-22).
    capsule_frames: the friction frames MJX gives plane-capsule contacts (not part of the
      MJCF; MJX only, README: "Contact frames"). 'c': the capsule's axis projected on the
      plane, as C MuJoCo sets them (envs_mjx/contact_frames.py); 'mjx': MJX 3.17's own,
      the world y axis for a capsule steeper than 60 degrees, as a third of the ant's
      feet on the floor are under random torques, turning their friction pyramids (every
      run before 2026-12-23).
    matmul_precision: the float32 matmul precision MJX's step is traced under (not part
      of the MJCF): 'highest' asks for full float32, the numerics the CPU tests check
      (the networks' matmuls keep JAX's default); 'default' is JAX's, which on H100/H200
      lets XLA run dots as TF32 (10-bit mantissa inputs), as every GPU run before
      `6f482b3` (2026-12-17) did. Measured on an H200: 'highest' costs 3 % of the physics;
      README: "Matmul precision". The CPU computes float32 either way.
    """

    integrator: Literal["euler", "implicitfast", "rk4"] = "euler"
    iterations: int = 10
    ls_iterations: int = 10
    cone: Literal["pyramidal", "elliptic"] = "pyramidal"
    eulerdamp: bool = True
    frictionless_walls: bool = False
    contacts: Literal["pruned", "hiro"] = "pruned"
    max_contacts: int | None = None
    solimp: str | None = None
    substeps: int = 5
    margins: Literal["floor", "hiro", "every_geom"] = "floor"
    capsule_frames: Literal["c", "mjx"] = "c"
    matmul_precision: Literal["default", "highest"] = "highest"

    def geom_margin(self) -> float:
        """The default margin of every geom but the floor."""
        return {"floor": 0.0, "hiro": PAIR_MARGIN / 2, "every_geom": GEOM_MARGIN}[self.margins]

    def floor_margin(self) -> float:
        """The floor plane's margin."""
        return {"floor": PAIR_MARGIN, "hiro": PAIR_MARGIN / 2, "every_geom": GEOM_MARGIN}[self.margins]


@dataclasses.dataclass(frozen=True)
class Box:
    """An axis-aligned static box standing on the floor: centre (x, y), half sizes, top z."""

    x: float
    y: float
    hx: float
    hy: float
    top: float
    is_wall: bool  # False: an AntFall platform (walkable top)


def cell_tops(layout: Layout) -> np.ndarray:
    """Top z of the solid column at each cell: walls 4 (8 elevated), platforms 4, else 0."""
    h = layout.height_offset
    tops = np.zeros((len(layout.grid), len(layout.grid[0])))
    for i, row in enumerate(layout.grid):
        for j, code in enumerate(row):
            if code == WALL:
                tops[i, j] = h + WALL_HEIGHT
            elif code != CHASM:
                tops[i, j] = h
    return tops


def fuse_columns(tops: np.ndarray) -> list[tuple[int, int, int, int, float]]:
    """Greedy cover of equal-top cells by rectangles (i0, j0, i1, j1, top), inclusive.

    Each cell with top > 0 lands in exactly one rectangle whose cells share its top, so
    the union of the boxes, hence the free space, is the per-cell one.
    """
    taken = np.zeros(tops.shape, bool)
    rects = []
    n_i, n_j = tops.shape
    for i in range(n_i):
        for j in range(n_j):
            top = tops[i, j]
            if top <= 0 or taken[i, j]:
                continue
            j1 = j
            while j1 + 1 < n_j and tops[i, j1 + 1] == top and not taken[i, j1 + 1]:
                j1 += 1
            i1 = i
            while i1 + 1 < n_i and all(
                tops[i1 + 1, k] == top and not taken[i1 + 1, k] for k in range(j, j1 + 1)
            ):
                i1 += 1
            taken[i : i1 + 1, j : j1 + 1] = True
            rects.append((i, j, i1, j1, float(top)))
    return rects


def static_boxes(layout: Layout, fuse: bool) -> list[Box]:
    """Wall and platform boxes of a layout: fused rectangles, or one box per cell (HIRO)."""
    tops = cell_tops(layout)
    if fuse:
        rects = fuse_columns(tops)
    else:
        rects = [(i, j, i, j, tops[i, j]) for i, j in np.argwhere(tops > 0)]
    boxes = []
    for i0, j0, i1, j1, top in rects:
        (x0, y0), (x1, y1) = layout.cell_centre(i0, j0), layout.cell_centre(i1, j1)
        boxes.append(
            Box(
                x=(x0 + x1) / 2,
                y=(y0 + y1) / 2,
                hx=(j1 - j0 + 1) * S / 2,
                hy=(i1 - i0 + 1) * S / 2,
                top=float(top),
                is_wall=top > layout.height_offset,
            )
        )
    return boxes


def block_reach(layout: Layout, block: Block, margin: float = 2 * GEOM_MARGIN
                ) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box (low, high) the block can ever occupy, given its slide ranges.

    Inflated by the pair margin of the block against a box (`margin`), and past each
    slide limit by SLIDE_OVERSHOOT, since a soft limit lets a shoved block past it.
    """
    (cx, cy), half, cz = block_geometry(layout, block)
    low = np.array([cx, cy, cz]) - half - margin
    high = np.array([cx, cy, cz]) + half + margin
    for k, axis in enumerate("xyz"):
        if axis in block.slide_ranges:
            rng = block.slide_ranges[axis]
            lo, hi = (-np.inf, np.inf) if rng is None else rng
            low[k] += lo - SLIDE_OVERSHOOT
            high[k] += hi + SLIDE_OVERSHOOT
    return low, high


def block_geometry(layout: Layout, block: Block) -> tuple[np.ndarray, np.ndarray, float]:
    """Start centre (x, y), half sizes (3,) and start centre z of a movable block."""
    half = np.array([S / 2 * block.shrink, S / 2 * block.shrink, WALL_HEIGHT / 2])
    return layout.cell_centre(*block.cell), half, layout.height_offset + WALL_HEIGHT / 2


def box_reachable(box: Box, low: np.ndarray, high: np.ndarray) -> bool:
    """Whether a static box intersects the (margin-inflated) reach of a block."""
    b_low = np.array([box.x - box.hx, box.y - box.hy, 0.0])
    b_high = np.array([box.x + box.hx, box.y + box.hy, box.top])
    return bool(np.all(b_low < high) and np.all(low < b_high))


def _ant_xml(z: float, pruned: bool) -> str:
    """HIRO ant body (SPEC 1). Pruned: only the torso and lower legs collide."""

    def geom(name: str, body: str) -> str:
        collide = (not pruned) or name in PRUNED_ANT_COLLIDERS
        bits = f'contype="{ANT_BIT if collide else 0}" conaffinity="0"'
        return f'<geom name="{name}" {bits} {body}/>'

    legs = [  # (body, aux geom, leg geom, ankle geom, direction, ankle axis, ankle range)
        ("front_left_leg", "aux_1", "left_leg_geom", "left_ankle_geom", (1, 1), "-1 1 0", "30 70"),
        ("front_right_leg", "aux_2", "right_leg_geom", "right_ankle_geom", (-1, 1), "1 1 0", "-70 -30"),
        ("back_leg", "aux_3", "back_leg_geom", "third_ankle_geom", (-1, -1), "-1 1 0", "-70 -30"),
        ("right_back_leg", "aux_4", "rightback_leg_geom", "fourth_ankle_geom", (1, -1), "1 1 0", "30 70"),
    ]
    parts = [
        f'<body name="torso" pos="0 0 {z}">',
        geom("torso_geom", 'pos="0 0 0" size="0.25" type="sphere"'),
        '<joint name="root" type="free" armature="0" damping="0" limited="false" margin="0.01" pos="0 0 0"/>',
    ]
    for body, aux, leg, ankle, (dx, dy), axis, rng in legs:
        n = aux[-1]
        a = f"{0.2 * dx} {0.2 * dy} 0"
        parts += [
            f'<body name="{body}" pos="0 0 0">',
            geom(f"{aux}_geom", f'fromto="0 0 0 {a}" size="0.08" type="capsule"'),
            f'<body name="{aux}" pos="{a}">',
            f'<joint name="hip_{n}" type="hinge" axis="0 0 1" pos="0 0 0" range="-30 30"/>',
            geom(leg, f'fromto="0 0 0 {a}" size="0.08" type="capsule"'),
            f'<body pos="{a}">',
            f'<joint name="ankle_{n}" type="hinge" axis="{axis}" pos="0 0 0" range="{rng}"/>',
            geom(ankle, f'fromto="0 0 0 {0.4 * dx} {0.4 * dy} 0" size="0.08" type="capsule"'),
            "</body></body></body>",
        ]
    parts.append("</body>")
    return "\n".join(parts)


def _motors_xml() -> str:
    """8 motors, gear 1, ctrlrange [-30, 30], in HIRO's order (leg 4 first)."""
    order = [4, 1, 2, 3]
    joints = [f"{kind}_{n}" for n in order for kind in ("hip", "ankle")]
    return "\n".join(
        f'<motor joint="{j}" ctrllimited="true" ctrlrange="-30 30" gear="1"/>' for j in joints
    )


def _block_xml(layout: Layout, k: int, block: Block, pruned: bool) -> str:
    """A movable block body with its SPEC slide joints (HIRO: armature 0, damping 0)."""
    (cx, cy), half, cz = block_geometry(layout, block)
    mass = block.mass
    joints = []
    for axis, vec in (("x", "1 0 0"), ("y", "0 1 0"), ("z", "0 0 1")):
        if axis not in block.slide_ranges:
            continue
        rng = block.slide_ranges[axis]
        limit = 'limited="false"' if rng is None else f'limited="true" range="{rng[0]} {rng[1]}"'
        # A block with no z joint has a weightless floor contact (README: "AntPush
        # block"); its floor friction is replaced by slide-joint frictionloss mu*m*g.
        floorless = pruned and "z" not in block.slide_ranges
        loss = f' frictionloss="{1.0 * mass * 9.81:.6g}"' if floorless else ""
        joints.append(
            f'<joint name="movable_{axis}_{k}" type="slide" axis="{vec}" armature="0" '
            f'damping="0" margin="0.01" pos="0 0 0" {limit}{loss}/>'
        )
    bit = 2 ** (k + 1)
    return (
        f'<body name="block_{k}" pos="{cx} {cy} {cz}">\n' + "\n".join(joints) + "\n"
        f'<geom name="block_{k}_geom" type="box" size="{half[0]} {half[1]} {half[2]}" '
        f'mass="{mass}" contype="{bit}" conaffinity="{ANT_BIT}" rgba="0.9 0.1 0.1 1"/>\n</body>'
    )


def substeps_of(model: mujoco.MjModel) -> int:
    """Physics steps per control step of a model built here (its timestep's share of
    CONTROL_DT)."""
    return round(CONTROL_DT / float(model.opt.timestep))


def build_xml(layout: Layout, config: PhysicsConfig) -> str:
    """MJCF of the HIRO ant in `layout` with the physics settings of `config`."""
    pruned = config.contacts == "pruned"
    block_bits = [2 ** (k + 1) for k in range(len(layout.blocks))]
    if config.margins not in ("floor", "hiro", "every_geom"):
        raise ValueError(f"margins must be 'floor', 'hiro' or 'every_geom', got {config.margins!r}")
    reaches = [block_reach(layout, b, 2 * config.geom_margin()) for b in layout.blocks]
    solimp = config.solimp or (".995 .995 .01" if layout.blocks else ".8 .8 .01")
    if config.substeps < 1:
        raise ValueError(f"substeps must be a positive count, got {config.substeps}")
    if len(solimp.split()) != 3:
        raise ValueError(f"solimp must be three numbers (dmin dmax width), got {solimp!r}")
    if config.matmul_precision not in ("default", "highest"):
        raise ValueError(f"matmul_precision must be 'default' or 'highest', got {config.matmul_precision!r}")
    if config.capsule_frames not in ("c", "mjx"):
        raise ValueError(f"capsule_frames must be 'c' or 'mjx', got {config.capsule_frames!r}")
    flags = "" if config.eulerdamp else '<flag eulerdamp="disable"/>'
    if config.max_contacts is not None and config.max_contacts < 1:
        raise ValueError(f"max_contacts must be a positive count or None, got {config.max_contacts}")
    # MJX misreads this numeric when it follows a multi-valued one: keep it first.
    custom = ("" if config.max_contacts is None else
              f'<custom><numeric name="max_contact_points" data="{config.max_contacts}"/></custom>\n')

    statics = []
    # Floor, when pruned: the ant, and the blocks that can fall (a z joint). A fallen
    # block held by its slide limit alone sinks 0.7 under the ant (the soft limit on a
    # 1 g body); the floor holds it flush, as in HIRO. A block without a z joint slides
    # with frictionloss instead (README: "Blocks").
    falling = [bit for bit, b in zip(block_bits, layout.blocks, strict=True)
               if "z" in b.slide_ranges]
    floor_aff = ANT_BIT | sum(falling if pruned else block_bits)
    statics.append(
        f'<geom name="floor" type="plane" size="40 40 40" pos="0 0 0" contype="0" '
        f'conaffinity="{floor_aff}" margin="{config.floor_margin():g}" rgba="0.8 0.9 0.8 1"/>'
    )
    for n, box in enumerate(static_boxes(layout, fuse=pruned)):
        aff = ANT_BIT
        for bit, (low, high) in zip(block_bits, reaches, strict=True):
            if not pruned or box_reachable(box, low, high):
                aff |= bit
        frictionless = config.frictionless_walls and box.is_wall
        extra = ' condim="1" priority="1"' if frictionless else ""
        rgba = "0.4 0.4 0.4 1" if box.is_wall else "0.6 0.5 0.3 1"
        statics.append(
            f'<geom name="{"wall" if box.is_wall else "platform"}_{n}" type="box" '
            f'pos="{box.x} {box.y} {box.top / 2}" size="{box.hx} {box.hy} {box.top / 2}" '
            f'contype="0" conaffinity="{aff}"{extra} rgba="{rgba}"/>'
        )
    blocks = [_block_xml(layout, k, b, pruned) for k, b in enumerate(layout.blocks)]
    return f"""<mujoco model="{layout.name}">
<compiler angle="degree" inertiafromgeom="true"/>
<option timestep="{CONTROL_DT / config.substeps:g}" integrator="{MJCF_INTEGRATORS[config.integrator]}"
        iterations="{config.iterations}" ls_iterations="{config.ls_iterations}"
        cone="{config.cone}">{flags}</option>
{custom}<default>
  <joint limited="true" armature="1" damping="1"/>
  <geom condim="3" margin="{config.geom_margin():g}" friction="1 0.5 0.5" solref=".02 1"
        solimp="{solimp}" density="5" rgba="0.8 0.6 0.4 1"/>
</default>
<worldbody>
{chr(10).join(statics)}
{_ant_xml(ANT_Z + layout.height_offset, pruned)}
{chr(10).join(blocks)}
</worldbody>
<actuator>
{_motors_xml()}
</actuator>
</mujoco>
"""


def build_model(layout: Layout, config: PhysicsConfig) -> mujoco.MjModel:
    """Compiled MjModel of `build_xml(layout, config)`."""
    return mujoco.MjModel.from_xml_string(build_xml(layout, config))
