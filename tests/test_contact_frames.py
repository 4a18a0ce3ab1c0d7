"""MJX's contacts against C MuJoCo's: the plane-capsule frames of envs_mjx/contact_frames.py,
and every other geom pair the Ant envs collide."""

from __future__ import annotations

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from mujoco.mjx._src import collision_driver

import envs_mjx
from envs_mjx import contact_frames

# Capsules resting on a plane at these angles from it (degrees) and headings: MJX's own
# collider keeps the projected axis only below 60 degrees; the ant's feet often are steeper.
TILTS = (10.0, 45.0, 59.0, 61.0, 75.0, 89.0)
HEADING = 30.0
RADIUS, HALF = 0.08, 0.2


def axis_angle(axis, degrees: float) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_axisAngle2Quat(quat, np.asarray(axis, float), np.radians(degrees))
    return quat


def capsules_on_a_plane() -> mujoco.MjModel:
    """One free capsule per tilt, its lower end 1 mm into the floor, spread along x."""
    bodies = []
    for i, tilt in enumerate(TILTS):
        # the capsule's axis (its z) tipped over by 90 - tilt about y, then turned by HEADING about z
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, axis_angle([0, 0, 1], HEADING), axis_angle([0, 1, 0], 90 - tilt))
        z = RADIUS + HALF * np.sin(np.radians(tilt)) - 0.001
        bodies.append(f'<body pos="{i} 0 {z}" quat="{" ".join(map(str, quat))}"><freejoint/>'
                      f'<geom type="capsule" size="{RADIUS} {HALF}"/></body>')
    xml = ('<mujoco><worldbody><geom name="floor" type="plane" size="20 20 1"/>'
           + "".join(bodies) + "</worldbody></mujoco>")
    return mujoco.MjModel.from_xml_string(xml)


def mjx_contacts(m: mujoco.MjModel, setting: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frames, dist, pos) of MJX's contacts within margin, traced under `setting`; a
    fresh function per setting, since the swap is invisible to JAX's trace cache."""
    with contact_frames.capsule_frames(setting):
        d = jax.jit(lambda mx, dx: mjx.forward(mx, dx))(mjx.put_model(m), mjx.make_data(m))
    c = d._impl.contact
    touching = np.asarray(c.dist) < 0
    return np.asarray(c.frame)[touching], np.asarray(c.dist)[touching], np.asarray(c.pos)[touching]


def c_contacts(m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    cons = [d.contact[i] for i in range(d.ncon)]
    return (np.stack([c.frame.reshape(3, 3) for c in cons]), np.array([c.dist for c in cons]),
            np.stack([c.pos for c in cons]))


def by_x(frames, dist, pos):
    order = np.argsort(pos[:, 0])
    return frames[order], dist[order], pos[order]


def test_c_frames_match_c_mujoco_at_every_tilt():
    """Every capsule touches with its lower end: one contact each, and under 'c' MJX's
    frame, distance and point are C's (float32) at every tilt, the steep ones included."""
    m = capsules_on_a_plane()
    c_frames, c_dist, c_pos = by_x(*c_contacts(m))
    x_frames, x_dist, x_pos = by_x(*mjx_contacts(m, "c"))
    assert len(c_dist) == len(x_dist) == len(TILTS)
    np.testing.assert_allclose(x_dist, c_dist, atol=1e-6)
    np.testing.assert_allclose(x_pos, c_pos, atol=1e-6)
    np.testing.assert_allclose(x_frames, c_frames, atol=1e-5)
    heading = np.radians(HEADING)  # C's tangent: the capsule's axis on the plane
    np.testing.assert_allclose(np.abs(c_frames[:, 1, :2] @ [np.cos(heading), np.sin(heading)]),
                               1.0, atol=1e-6)


def test_mjx_setting_is_mjx_own_collider_and_the_table_is_restored():
    """'mjx' traces MJX's own plane-capsule collider (every run before 2026-12-23), which
    differs from C's only above 60 degrees; either context leaves MJX's table as it was,
    nested or not, and on an error."""
    key = (mjx.GeomType.PLANE, mjx.GeomType.CAPSULE)
    table = collision_driver._COLLISION_FUNC
    own = table[key]
    m = capsules_on_a_plane()
    c_frames, _, c_pos = by_x(*c_contacts(m))
    x_frames, _, _ = by_x(*mjx_contacts(m, "mjx"))
    steep = np.array(TILTS) > 60
    np.testing.assert_allclose(x_frames[~steep], c_frames[~steep], atol=1e-5)
    assert np.abs(x_frames[steep] - c_frames[steep]).max() > 0.1
    with contact_frames.capsule_frames("c"):
        assert table[key] is contact_frames.plane_capsule
        with contact_frames.capsule_frames("mjx"):
            assert table[key] is own
        assert table[key] is contact_frames.plane_capsule
    assert table[key] is own
    with pytest.raises(KeyError), contact_frames.capsule_frames("c"):
        raise KeyError("inside")
    assert table[key] is own


def test_a_trace_in_another_thread_keeps_its_own_setting():
    """Two threads under different settings, each checking the table through a pause:
    the swap is held for the length of a context, so neither sees the other's."""
    import threading
    import time

    key = (mjx.GeomType.PLANE, mjx.GeomType.CAPSULE)
    table = collision_driver._COLLISION_FUNC
    wanted = {"c": contact_frames.plane_capsule, "mjx": table[key]}
    seen: dict[str, list[bool]] = {"c": [], "mjx": []}

    def trace(setting: str) -> None:
        with contact_frames.capsule_frames(setting):
            for _ in range(5):
                seen[setting].append(table[key] is wanted[setting])
                time.sleep(0.01)

    threads = [threading.Thread(target=trace, args=(s,)) for s in ("c", "mjx", "c")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(seen["c"]) == 10 and len(seen["mjx"]) == 5 and all(seen["c"] + seen["mjx"])
    assert table[key] is wanted["mjx"]


def test_unknown_capsule_frames_is_a_clear_error():
    with pytest.raises(ValueError, match="capsule_frames"):
        envs_mjx.make("antmaze", capsule_frames="pyramid")
    with pytest.raises(ValueError, match="capsule_frames"), contact_frames.capsule_frames("C"):
        pass


# Every pair type the envs collide (static geom, moving geom): the floor against the
# torso, the feet and AntFall's block; walls and platforms (boxes) against the torso
# and the feet; blocks against walls and platforms (box-box, axis-aligned: blocks only
# slide).
PAIRS = (("plane", "sphere"), ("plane", "capsule"), ("plane", "box"),
         ("box", "sphere"), ("box", "capsule"), ("box", "box"))
SIZES = {"sphere": (0.25,), "capsule": (RADIUS, HALF), "box": (0.3, 0.2, 0.15)}
DEPTH = 0.005


def lowest(kind: str, quat: np.ndarray) -> float:
    """How far below its centre a geom of `kind` in orientation `quat` reaches."""
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    column_z = mat.reshape(3, 3)[2]  # world z of each body axis
    size = SIZES[kind]
    if kind == "sphere":
        return size[0]
    if kind == "capsule":
        return size[0] + size[1] * abs(column_z[2])
    return float(np.abs(column_z) @ size)


def pair_model(static: str, moving: str, quat: np.ndarray, x: float, y: float) -> mujoco.MjModel:
    """The moving geom DEPTH into the static one's top face (z = 0), at (x, y)."""
    ground = ('<geom type="plane" size="5 5 1"/>' if static == "plane"
              else '<geom type="box" size="1 1 0.5" pos="0 0 -0.5"/>')
    z = lowest(moving, quat) - DEPTH
    joint = "<freejoint/>" if moving != "box" else "".join(
        f'<joint type="slide" axis="{a}"/>' for a in ("1 0 0", "0 1 0", "0 0 1"))
    size = " ".join(map(str, SIZES[moving]))
    return mujoco.MjModel.from_xml_string(
        f'<mujoco><worldbody>{ground}<body pos="{x} {y} {z}" quat="{" ".join(map(str, quat))}">'
        f'{joint}<geom type="{moving}" size="{size}"/></body></worldbody></mujoco>')


def tangent_angle(frame: np.ndarray) -> float:
    """The first tangent's angle in the contact plane, modulo 90 degrees: a pyramid of
    four edges is the same turned by 90 degrees or mirrored."""
    n, t = frame[0], frame[1]
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = a - n * (n @ a)
    e1 /= np.linalg.norm(e1)
    return float(np.degrees(np.arctan2(t @ np.cross(n, e1), t @ e1)) % 90)


@pytest.mark.parametrize("static,moving", PAIRS)
def test_mjx_contacts_match_c_mujoco_on_every_pair_the_envs_use(static: str, moving: str):
    """Random orientations (a box on a box: axis-aligned, straddling the edge), the
    moving geom 5 mm deep: MJX (under the envs' 'c' frames) finds C's contacts, at C's
    depths and normals, with pyramids turned as C's. Box on box: MJX puts the points on
    the lower face, C half a depth above (the blocks cannot rotate, so no moment)."""
    rng = np.random.default_rng(0)
    forward = jax.jit(lambda mx, dx: mjx.forward(mx, dx))
    for _ in range(6):
        if static == moving == "box":
            quat, x, y = np.array([1.0, 0, 0, 0]), rng.uniform(0.75, 1.25), rng.uniform(-0.5, 0.5)
        else:
            quat, x, y = rng.normal(size=4), 0.1, 0.2
            quat /= np.linalg.norm(quat)
        m = pair_model(static, moving, quat, x, y)
        with contact_frames.capsule_frames("c"):
            d = forward(mjx.put_model(m), mjx.make_data(m))
        c = d._impl.contact
        touching = np.asarray(c.dist) < 0
        x_frames, x_dist, x_pos = (np.asarray(c.frame)[touching], np.asarray(c.dist)[touching],
                                   np.asarray(c.pos)[touching])
        c_frames, c_dist, c_pos = c_contacts(m)
        assert len(x_dist) == len(c_dist) >= 1, (len(x_dist), len(c_dist))
        order_x, order_c = (np.lexsort(np.round(p[:, :2], 4).T) for p in (x_pos, c_pos))
        np.testing.assert_allclose(x_dist[order_x], c_dist[order_c], atol=1e-5)
        np.testing.assert_allclose(x_frames[order_x, 0], c_frames[order_c, 0], atol=1e-5)
        np.testing.assert_allclose([tangent_angle(f) for f in x_frames[order_x]],
                                   [tangent_angle(f) for f in c_frames[order_c]], atol=1e-3)
        along = 2 if static == moving == "box" else 3
        np.testing.assert_allclose(x_pos[order_x, :along], c_pos[order_c, :along], atol=1e-5)
