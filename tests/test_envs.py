"""Tests of envs_mjx: interface (MJX), geometry and physics (C MuJoCo on env.mj_model),
and MJX-vs-C agreement. One compiled (vmapped) reset and step per env, shared by every
MJX test through a module-scoped fixture; long physics runs use C MuJoCo."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import OPTIMISED  # tests/ is on sys.path (pytest's default import mode)
from mujoco import mjx

import envs_mjx
from envs_mjx.layouts import CHASM, WALL, S, get_layout
from envs_mjx.mjcf import substeps_of
from envs_mjx.scripted import SOLUTION_PATHS, drag_c, drag_force

ANTS = ("antmaze", "antpush", "antfall")
BATCH = 4
# MJX (float32) vs C MuJoCo (float64), same model and random torques: max |qpos| difference
MJX_C_TOL_FLIGHT = 1e-3  # ant qpos, 6 control steps, no contacts
MJX_C_TOL_CONTACT = 1e-3  # ant qpos, 8 control steps through landing and walking (< 3e-5)
MJX_C_TOL_FLOOR = 1e-3  # torso, 3 control steps on the floor plane (8e-7; 0.013 under MJX's own frames)
MJX_C_TOL_BLOCK = 1e-3  # block qpos (< 5e-5; 0.017 under a margin on box pairs)


# The envs whose MJX step the dragged-ant tests run for 1,200 steps: theirs is compiled
# with XLA's optimisations (AntFall, 4 envs, 2-core CPU, 2026-12-20: 28 s to compile,
# 17.5 ms a step, against 17 s and 46 ms); AntMaze's runs a few dozen steps.
DRAGGED = ("antpush", "antfall")


class Compiled:
    """An env with its jitted vmapped reset and step (compiled once per module)."""

    def __init__(self, name: str):
        self.env = envs_mjx.make(name)
        self.reset = jax.jit(jax.vmap(self.env.reset))
        options = OPTIMISED if name in DRAGGED else None
        self.step = jax.jit(jax.vmap(self.env.step), compiler_options=options)


@pytest.fixture(scope="module", params=ANTS)
def compiled(request) -> Compiled:
    return Compiled(request.param)


@pytest.fixture(scope="module", params=ANTS)
def model(request) -> tuple[str, mujoco.MjModel]:
    """The C model of each env (default config), without compiling MJX code."""
    return request.param, envs_mjx.make(request.param).mj_model


def random_actions(key: jax.Array, n: int) -> jax.Array:
    return jax.random.uniform(key, (n, BATCH, 8), minval=-30.0, maxval=30.0)


def wall_cells(name: str) -> list[tuple[int, int]]:
    return get_layout(name).cells_of(WALL)


def torso_in_wall_cell(name: str, xy: np.ndarray) -> np.ndarray:
    """Whether each torso position (..., 2) lies inside a wall cell."""
    layout = get_layout(name)
    inside = np.zeros(xy.shape[:-1], bool)
    for i, j in wall_cells(name):
        c = layout.cell_centre(i, j)
        inside |= np.all(np.abs(xy - c) < S / 2, axis=-1)
    return inside


# ---------------------------------------------------------------- interface (MJX)


def test_reset_step_shapes_and_no_nan(compiled: Compiled):
    env = compiled.env
    state = compiled.reset(jax.random.split(jax.random.PRNGKey(0), BATCH))
    assert state.obs.shape == (BATCH, 30) and state.obs.dtype == jnp.float32
    assert state.info["goal"].shape == (BATCH, env.goal_dims)
    assert np.all(state.info["t"] == 0) and np.all(state.obs[:, -1] == 0)
    for a in random_actions(jax.random.PRNGKey(1), 10):
        state = compiled.step(state, a)
    assert state.obs.shape == (BATCH, 30) and state.reward.shape == (BATCH,)
    assert np.all(np.isfinite(state.obs)) and np.all(np.isfinite(state.reward))
    assert np.all(state.info["t"] == 10)
    np.testing.assert_allclose(state.obs[:, -1], 0.01, rtol=1e-6)
    assert np.all(state.done == 0)
    dist = np.linalg.norm(state.obs[:, : env.goal_dims] - state.info["goal"], axis=-1)
    np.testing.assert_allclose(state.metrics["distance"], dist, rtol=1e-5)
    np.testing.assert_allclose(state.reward, -dist, rtol=1e-5)
    np.testing.assert_array_equal(state.metrics["success"], dist < 5.0)


def test_upright_is_the_torso_up_axis(compiled: Compiled):
    """``upright`` matches MJX's own torso frame (xmat[2, 2] from kinematics at reset),
    and reads -1 on the back and 0 on the side."""
    env = compiled.env
    state = compiled.reset(jax.random.split(jax.random.PRNGKey(4), BATCH))
    torso = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    frame_z = np.asarray(state.pipeline_state.xmat)[:, torso, 2, 2]
    np.testing.assert_allclose(state.metrics["upright"], frame_z, atol=1e-5)
    assert np.all(frame_z > 0.9) and not np.all(frame_z == 1.0)  # reset noise tilts it
    h = np.sqrt(0.5)
    for quat, want in (((0.0, 1.0, 0.0, 0.0), -1.0), ((h, h, 0.0, 0.0), 0.0),
                       ((h, 0.0, 0.0, h), 1.0)):  # on its back, on its side, turned
        obs = state.obs[0].at[3:7].set(jnp.asarray(quat))
        _, metrics = env._task(obs, env.eval_goal)
        assert float(metrics["upright"]) == pytest.approx(want, abs=1e-6)


def test_a_diverged_step_is_undone_and_reported_in_its_env_alone(compiled: Compiled):
    """NaN torques (env 1) and a velocity past C MuJoCo's mjMAXVAL (env 2) make the physics
    diverge: those envs keep their bodies where they were, at rest, with finite
    observations and ``physics_failed`` 1; the other envs step exactly as they would
    have, and the held env steps on normally."""
    state = compiled.reset(jax.random.split(jax.random.PRNGKey(7), BATCH))
    for a in random_actions(jax.random.PRNGKey(8), 3):
        state = compiled.step(state, a)
    assert np.all(np.asarray(state.metrics["physics_failed"]) == 0)
    data = state.pipeline_state
    state = state.replace(pipeline_state=data.replace(qvel=data.qvel.at[2, 0].set(1e11)))
    action = random_actions(jax.random.PRNGKey(9), 1)[0]
    healthy = compiled.step(state, action)
    broken = compiled.step(state, action.at[1].set(jnp.nan))
    np.testing.assert_array_equal(broken.metrics["physics_failed"], [0.0, 1.0, 1.0, 0.0])
    assert np.all(np.isfinite(broken.obs))
    before = state.pipeline_state
    for i in (1, 2):
        np.testing.assert_array_equal(broken.pipeline_state.qpos[i], before.qpos[i])
        assert np.all(np.asarray(broken.pipeline_state.qvel[i]) == 0)
    for i in (0, 3):
        np.testing.assert_array_equal(broken.obs[i], healthy.obs[i])
    on = compiled.step(broken, action)
    np.testing.assert_array_equal(on.metrics["physics_failed"], [0.0, 0.0, 0.0, 0.0])
    assert np.all(np.isfinite(on.obs)) and np.any(on.obs[1] != broken.obs[1])


def test_attributes(compiled: Compiled):
    env = compiled.env
    assert (env.observation_size, env.action_size, env.action_limit) == (30, 8, 30.0)
    assert env.episode_length == 500 and env.dt == pytest.approx(0.1)
    low, high = env.world_bounds
    assert low.shape == high.shape == env.eval_goal.shape == (env.goal_dims,)
    assert np.all(low <= env.eval_goal) and np.all(env.eval_goal <= high)
    assert env.mj_model.opt.timestep == pytest.approx(0.02)


def test_reset_draws_fresh_noise(compiled: Compiled):
    env = compiled.env
    keys = jax.random.split(jax.random.PRNGKey(2), BATCH)
    a, b = compiled.reset(keys), compiled.reset(jax.random.split(keys[0], BATCH))
    qpos0 = env.mj_model.qpos0
    for s in (a, b):
        q = np.asarray(s.pipeline_state.qpos)
        assert len({tuple(row) for row in q[:, :15].round(6)}) == BATCH  # keys differ
        assert np.all(np.abs(q[:, :3] - qpos0[:3]) <= 0.1 + 1e-6)
        np.testing.assert_allclose(q[:, 15:], np.broadcast_to(qpos0[15:], q[:, 15:].shape))
        assert np.all(np.asarray(s.pipeline_state.qvel)[:, 14:] == 0)  # blocks at rest
    assert not np.allclose(a.obs, b.obs)  # successive resets differ
    if env.goal_dims == 2 and env.layout.name == "antmaze":
        assert not np.allclose(a.info["goal"], b.info["goal"])
        assert np.all(a.info["goal"] >= -4) and np.all(a.info["goal"] <= 20)
    else:
        np.testing.assert_allclose(a.info["goal"], np.broadcast_to(env.eval_goal, a.info["goal"].shape))


def test_with_goal_recomputes_reward(compiled: Compiled):
    env = compiled.env
    state = compiled.reset(jax.random.split(jax.random.PRNGKey(3), BATCH))
    goal = jnp.broadcast_to(env.eval_goal, (BATCH, env.goal_dims))
    moved = jax.vmap(env.with_goal)(state, goal)
    dist = np.linalg.norm(moved.obs[:, : env.goal_dims] - goal, axis=-1)
    np.testing.assert_allclose(moved.reward, -dist, rtol=1e-5)
    np.testing.assert_allclose(moved.metrics["distance"], dist, rtol=1e-5)
    np.testing.assert_array_equal(moved.info["goal"], goal)


def test_mjx_ant_stays_out_of_walls(compiled: Compiled):
    """Ants thrown at 3 m/s at the nearest wall, stepped in MJX, stay out of it."""
    name = compiled.env.layout.name
    state = compiled.reset(jax.random.split(jax.random.PRNGKey(4), BATCH))
    qvel = state.pipeline_state.qvel
    direction = jnp.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.0, 1.0]])  # walls/blocks
    state = state.replace(pipeline_state=state.pipeline_state.replace(qvel=qvel.at[:, :2].set(3 * direction)))
    xy = []
    for a in random_actions(jax.random.PRNGKey(5), 30):
        state = compiled.step(state, a)
        xy.append(np.asarray(state.obs[:, :2]))
    assert not torso_in_wall_cell(name, np.stack(xy)).any()


def mjx_and_c(compiled: Compiled, lift: float, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """qpos (BATCH, nq) after `steps` control steps of the same random torques from the
    same reset state (torso lifted by `lift`), by the compiled env step and by mj_step,
    and whether each C rollout's ant had a contact within margin on some physics step."""
    env = compiled.env
    state = compiled.reset(jax.random.split(jax.random.PRNGKey(6), BATCH))
    data = state.pipeline_state
    state = state.replace(pipeline_state=data.replace(qpos=data.qpos.at[:, 2].add(lift)))
    start = state.pipeline_state
    actions = random_actions(jax.random.PRNGKey(7), steps)
    for a in actions:
        state = compiled.step(state, a)
    m, d = env.mj_model, mujoco.MjData(env.mj_model)
    ant = m.body_rootid[m.geom_bodyid] == m.body("torso").id  # per geom
    c_qpos, touched = [], []
    for b in range(BATCH):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = np.asarray(start.qpos[b]), np.asarray(start.qvel[b])
        touched.append(False)
        for a in actions:
            d.ctrl[:] = np.asarray(a[b])
            for _ in range(substeps_of(m)):
                mujoco.mj_step(m, d)
                touched[-1] |= any(c.dist < c.includemargin and ant[c.geom].any()
                                   for c in (d.contact[i] for i in range(d.ncon)))
        c_qpos.append(d.qpos.copy())
    return np.asarray(state.pipeline_state.qpos), np.stack(c_qpos), np.asarray(touched)


def test_mjx_matches_c_mujoco_in_flight(compiled: Compiled):
    """Without contacts (ant lifted 3 m; it lands after ~8 control steps) mjx.step and
    mj_step agree to float32 accuracy (measured <= 1e-5): actuation, joint limits,
    damping and Euler are the same."""
    mjx_q, c_q, touched = mjx_and_c(compiled, lift=3.0, steps=6)
    assert not touched.any()
    np.testing.assert_allclose(mjx_q[:, :15], c_q[:, :15], atol=MJX_C_TOL_FLIGHT)


def test_mjx_matches_c_mujoco_with_contacts(compiled: Compiled):
    """The reset drop onto the floor (AntFall: its box platform) and 8 control steps of
    random torques: MJX and C agree to float32 (measured < 3e-5). Two MJX defects made
    them part by 0.2-0.4 within these 8 steps (README, "MJX vs C MuJoCo"): its box
    colliders ignore a margin (models before 2026-12-22), and its plane-capsule frames
    turn a steep foot's friction pyramid (envs_mjx/contact_frames.py)."""
    mjx_q, c_q, touched = mjx_and_c(compiled, lift=0.0, steps=8)
    assert touched.all()
    np.testing.assert_allclose(mjx_q[:, :15], c_q[:, :15], atol=MJX_C_TOL_CONTACT)
    np.testing.assert_allclose(mjx_q[:, 15:], c_q[:, 15:], atol=MJX_C_TOL_BLOCK)


@pytest.mark.parametrize("compiled", ["antfall"], indirect=True)
def test_mjx_ant_stands_on_the_antfall_platform_as_c_mujoco_does(compiled: Compiled):
    """The ant stands on a box (AntFall's platform), where MJX's collider reports a
    contact only once the geoms overlap. With a margin on box pairs (the models before
    2026-12-22: 0.02) its contacts switched on a margin deep and the standing ant hopped,
    on the platform in half its physics steps and 0.05 lower than in C (README: "Contact
    margins"); with none, zero torques hold it as still as C MuJoCo does, as high."""
    env = compiled.env
    state = compiled.reset(jax.random.split(jax.random.PRNGKey(8), BATCH))
    start = state.pipeline_state
    zero = jnp.zeros((BATCH, env.action_size))
    z_mjx = []
    for _ in range(60):
        state = compiled.step(state, zero)
        z_mjx.append(np.asarray(state.pipeline_state.qpos[:, 2]))
    m, d = env.mj_model, mujoco.MjData(env.mj_model)
    z_c = []
    for b in range(BATCH):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = np.asarray(start.qpos[b]), np.asarray(start.qvel[b])
        z_c.append([])
        for _ in range(60):
            mujoco.mj_step(m, d, nstep=5)
            z_c[-1].append(d.qpos[2])
    z_mjx, z_c = np.stack(z_mjx)[40:], np.asarray(z_c).T[40:]  # (20, BATCH), settled
    assert np.abs(z_mjx.mean(0) - z_c.mean(0)).max() < 0.01, (z_mjx.mean(0), z_c.mean(0))
    assert z_mjx.std(0).max() < 0.004, z_mjx.std(0)  # the hop: 0.008 in one env's 1,000 steps


def test_contact_margins_are_hiros_on_the_floor_and_none_on_boxes():
    """HIRO's pairs have margin 0.01 (MuJoCo 1.50 took the larger geom margin); MuJoCo 4
    and MJX add the two, and MJX's box colliders ignore it. The default puts 0.01 on the
    floor alone; 'hiro' gives every pair 0.01, 'every_geom' every geom 0.01 (pairs 0.02)."""
    for margins, floor_pair, box_pair in (("floor", 0.01, 0.0), ("hiro", 0.01, 0.01),
                                          ("every_geom", 0.02, 0.02)):
        m = envs_mjx.make("antfall", margins=margins).mj_model
        floor = m.geom("floor").id
        others = [g for g in range(m.ngeom) if g != floor]
        assert m.geom_margin[floor] + m.geom_margin[m.geom("torso_geom").id] == pytest.approx(floor_pair)
        assert 2 * m.geom_margin[others] == pytest.approx(np.full(len(others), box_pair))
    with pytest.raises(ValueError, match="margins"):
        envs_mjx.make("antfall", margins="max")


def test_antfall_block_past_its_limit_hangs_on_the_far_platform():
    """A shoved block overshoots its soft y limit of 8 (README, "Blocks"); past 8.04 its
    north edge is over the far platform, which holds it up, as in HIRO. The block's reach
    once ended at its nominal limit, so the far platform did not collide with it, and a
    block pushed past the limit sank through the platform's edge into the chasm."""
    m = envs_mjx.make("antfall").mj_model
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    d.qpos[:2] = [0.0, -2.0]  # ant out of the way
    d.qpos[15] = 7.0
    d.xfrc_applied[m.body("block_0").id, 1] = 1.0  # a hard, sustained shove north
    mujoco.mj_step(m, d, nstep=5 * 100)
    assert d.qpos[15] > 8.04, d.qpos[15:17]  # past the limit
    assert d.qpos[16] > -0.5, d.qpos[15:17]  # held at platform height by the far edge


# ---------------------------------------------------------------- make()


def test_make_rejects_unknown_name_and_override():
    with pytest.raises(ValueError, match="antmaze"):
        envs_mjx.make("antmaze2")
    with pytest.raises(ValueError, match="integrator"):
        envs_mjx.make("antmaze", not_a_setting=1)


def test_make_applies_override():
    env = envs_mjx.make("antmaze", integrator="rk4", iterations=7)
    assert env.mj_model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert env.mj_model.opt.iterations == 7


def test_matmul_precision_reaches_every_physics_dot_and_only_them():
    """``matmul_precision="highest"`` traces MJX's step and reset kinematics with full
    float32 dots (on H100/H200 the default lets them run as TF32); the default leaves
    JAX's setting alone; neither changes the MJCF."""
    import re

    def dots(env, fn, *args):
        text = str(jax.make_jaxpr(fn)(*args))
        return len(re.findall(r"dot_general\[", text)), text.count("Precision.HIGHEST")

    default, highest = (envs_mjx.make("antmaze", matmul_precision=p) for p in ("default", "highest"))
    assert default.xml == highest.xml
    state = jax.eval_shape(default.reset, jax.random.PRNGKey(0))  # traced, never run
    action = jnp.zeros(default.action_size)
    n_step, highest_default = dots(default, default.step, state, action)
    n_step_h, highest_step = dots(highest, highest.step, state, action)
    assert n_step == n_step_h > 50 and highest_default == 0
    assert highest_step >= 0.9 * n_step  # the rest: MJX's own explicit Precision.HIGH
    assert dots(highest, highest.reset, jax.random.PRNGKey(0))[1] > 0
    with pytest.raises(ValueError, match="matmul_precision must be"):
        envs_mjx.make("antmaze", matmul_precision="tf32")


def test_contact_cap_sizes_the_contact_slots():
    """``max_contacts`` reaches MJX: K contact slots (4 constraint rows each, pyramidal
    condim 3) instead of one per candidate pair; a count below 1 is refused."""
    uncapped = envs_mjx.make("antpush", max_contacts=None)
    capped = envs_mjx.make("antpush", max_contacts=12)
    slots = [mjx.make_data(e.mjx_model)._impl.contact.dist.shape[0] for e in (uncapped, capped)]
    assert slots == [109, 12]
    rows = [mjx.make_data(e.mjx_model)._impl.efc_J.shape[0] for e in (uncapped, capped)]
    assert rows[0] - rows[1] == 4 * (109 - 12)
    with pytest.raises(ValueError, match="max_contacts"):
        envs_mjx.make("antpush", max_contacts=0)


def test_solimp_default_is_the_specs_and_can_be_swapped():
    """SPEC 2: every geom is stiff (solimp .995) in a maze with a movable block, soft (.8)
    without; ``solimp=`` swaps it for a physics study; a malformed value is refused."""
    firsts = {name: envs_mjx.make(name).mj_model.geom_solimp[:, 0] for name in ANTS}
    assert np.allclose(firsts["antmaze"], 0.8)
    assert np.allclose(firsts["antpush"], 0.995) and np.allclose(firsts["antfall"], 0.995)
    soft = envs_mjx.make("antfall", solimp=".8 .8 .01").mj_model.geom_solimp
    assert np.allclose(soft[:, :3], [0.8, 0.8, 0.01])
    with pytest.raises(ValueError, match="solimp"):
        envs_mjx.make("antfall", solimp=".8 .8")


def test_substeps_keep_the_control_step_at_a_tenth_of_a_second():
    """``substeps=`` splits the 0.1 s control step finer (SPEC: 5 of 0.02); the env steps
    that many times and the C-MuJoCo scripts read it off the model; 0 is refused."""
    env = envs_mjx.make("antfall", substeps=10)
    assert env.mj_model.opt.timestep == pytest.approx(0.01)
    assert env.n_frames == 10 and env.dt == pytest.approx(0.1)
    assert substeps_of(env.mj_model) == 10 and substeps_of(envs_mjx.make("antfall").mj_model) == 5
    with pytest.raises(ValueError, match="substeps"):
        envs_mjx.make("antfall", substeps=0)


# Starts pulled into a wall (AntMaze) or a block (AntPush, AntFall): (start xy, target xy).
PRESSED = {"antmaze": ((18.5, 0.0), (24.0, 0.0)), "antpush": ((-4.6, 8.0), (4.0, 8.0)),
           "antfall": ((8.0, 2.5), (8.0, 11.0))}


@pytest.mark.slow
@pytest.mark.parametrize("name", ANTS)
def test_contact_cap_changes_nothing_below_it(name):
    """Capped and uncapped MJX agree to float32 summation order over 10 control steps of
    an ant that starts beside a wall or the block, lands and is dragged towards it under
    random torques (the cap drops only contacts beyond margin, which carry no force).
    Longer, both diverge chaotically: ``experiments/contact_budget.py`` compares that
    with the chaos floor."""
    from experiments.contact_budget import rollouts

    (x, y), target = PRESSED[name]
    env = envs_mjx.make(name, max_contacts=None)
    qpos = np.tile(env.mj_model.qpos0, (2, 1))
    qpos[:, :2] = [x, y]
    torques = 0.3 * np.random.default_rng(0).uniform(-30, 30, (2, 10, 8))
    targets = np.tile(np.asarray(target), (10, 1))
    cap = envs_mjx.make(name).config.max_contacts
    free = rollouts(env, qpos, torques, np.zeros((2, 2)), targets)
    capped = rollouts(envs_mjx.make(name, max_contacts=cap), qpos, torques, np.zeros((2, 2)), targets)
    assert free["within"].max() >= 3 and capped["within"].max() < cap  # feet down
    np.testing.assert_allclose(capped["qpos"], free["qpos"], atol=1e-4)


# ---------------------------------------------------------------- geometry (C MuJoCo)


def wall_contact(m: mujoco.MjModel, xyz: np.ndarray) -> bool:
    """Whether the torso, placed at xyz, touches a wall geom."""
    d = mujoco.MjData(m)
    d.qpos[:3] = xyz
    mujoco.mj_forward(m, d)
    torso = m.geom("torso_geom").id
    for c in d.contact[: d.ncon]:
        other = c.geom2 if c.geom1 == torso else c.geom1 if c.geom2 == torso else None
        if other is not None and m.geom(other).name.startswith("wall"):
            return True
    return False


def test_torso_touches_walls_exactly_in_wall_cells(model):
    name, m = model
    layout = get_layout(name)
    z = 0.75 + layout.height_offset
    for i, j in wall_cells(name):
        assert wall_contact(m, [*layout.cell_centre(i, j), z]), (i, j)
    for i, j in layout.cells_of(0, CHASM):
        assert not wall_contact(m, [*layout.cell_centre(i, j), z]), (i, j)


def surface_height(m: mujoco.MjModel, d: mujoco.MjData, xy) -> tuple[float, str]:
    """Height and geom name of the first surface a vertical ray from z=20 hits at xy."""
    geom = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(m, d, np.array([*xy, 20.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geom)
    return 20.0 - dist, m.geom(geom[0]).name


def test_antfall_platforms_and_chasm():
    m = envs_mjx.make("antfall").mj_model
    layout = get_layout("antfall")
    d = mujoco.MjData(m)
    d.qpos[:3] = [100.0, 100.0, 0.75]  # ant out of the way of the rays
    mujoco.mj_forward(m, d)
    for i, j in layout.cells_of(0, CHASM):
        code = layout.grid[i][j]
        top, geom = surface_height(m, d, layout.cell_centre(i, j) + 1.0)
        expected = {CHASM: (0.0, "floor"), "M": (8.0, "block_0_geom")}.get(code, (4.0, "platform"))
        assert top == pytest.approx(expected[0], abs=1e-6), (i, j)
        assert geom.startswith(expected[1]), (i, j, geom)


# ---------------------------------------------------------------- physics (C MuJoCo)


def c_rollouts(m: mujoco.MjModel, name: str, n: int, steps: int, push: float, seed: int) -> np.ndarray:
    """Torso xy (n, steps, 2) of C rollouts from spread starts under random torques and a
    constant random-direction push on the torso (drives ants into walls)."""
    layout = get_layout(name)
    rng = np.random.default_rng(seed)
    free = [c for c in layout.cells_of(0) if layout.grid[c[0]][c[1]] != "M"]  # not in a block
    torso = m.body("torso").id
    out = np.zeros((n, steps, 2))
    d = mujoco.MjData(m)
    for k in range(n):
        mujoco.mj_resetData(m, d)
        d.qpos[:2] = layout.cell_centre(*free[k % len(free)]) + rng.uniform(-3, 3, 2)
        angle = rng.uniform(0, 2 * np.pi)
        d.xfrc_applied[torso, :2] = push * np.array([np.cos(angle), np.sin(angle)])
        for t in range(steps):
            d.ctrl[:] = rng.uniform(-30, 30, 8)
            mujoco.mj_step(m, d, nstep=5)
            out[k, t] = d.qpos[:2]
    return out


def test_torso_never_enters_wall_cell(model):
    name, m = model
    xy = c_rollouts(m, name, n=16, steps=250, push=3.0, seed=0)  # 20k physics steps
    assert not torso_in_wall_cell(name, xy).any()
    moved = np.linalg.norm(xy[:, -1] - xy[:, 0], axis=-1)
    assert np.median(moved) > 2.0  # the push really drove them (towards walls)


def settle_next_to(m, d, xy, push_xy, steps: int) -> None:
    """Place the ant at xy and push its torso with push_xy newtons for `steps` control steps."""
    mujoco.mj_resetData(m, d)
    d.qpos[:2] = xy
    d.xfrc_applied[m.body("torso").id, :2] = push_xy
    mujoco.mj_step(m, d, nstep=5 * steps)


def test_antpush_ant_pushes_block():
    m = envs_mjx.make("antpush").mj_model
    d = mujoco.MjData(m)
    settle_next_to(m, d, [-8.0, 8.0], [0.0, 0.0], steps=20)  # ant one cell away
    # A free block only settles off its corner contacts with the walls (<= 2 margins).
    assert np.all(np.abs(d.qpos[15:17]) < 0.03)
    # Ant left of the block, dragged +x by 12 N (over its floor friction, ~9 N).
    settle_next_to(m, d, [-4.6, 8.0], [12.0, 0.0], steps=50)
    assert d.qpos[15] > 2.0, d.qpos[15:17]  # block slid +x along the corridor
    assert abs(d.qpos[16]) < 0.05


def test_antfall_block_fills_chasm_flush():
    """Block pushed +y drops into the chasm; its top ends flush with the platforms (z=4)."""
    m = envs_mjx.make("antfall").mj_model
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    d.qpos[:2] = [0.0, -2.0]  # ant out of the way
    block = m.body("block_0").id
    d.xfrc_applied[block, 1] = 0.2
    mujoco.mj_step(m, d, nstep=5 * 300)
    half_z = m.geom("block_0_geom").size[2]
    top = d.xpos[block][2] + half_z
    assert d.qpos[15] == pytest.approx(8.0, abs=0.05)  # y slide at its limit: over the chasm
    assert top == pytest.approx(4.0, abs=0.05)  # flush with the platform tops
    d.xfrc_applied[block] = 0
    mujoco.mj_step(m, d, nstep=5 * 50)
    assert d.xpos[block][2] + half_z == pytest.approx(4.0, abs=0.05)  # and stays there


ANTFALL_PATH = SOLUTION_PATHS["antfall"]
ANTPUSH_PATH = SOLUTION_PATHS["antpush"]


def fresh(name: str):
    """An env, its C MuJoCo model and a data at the initial state."""
    env = envs_mjx.make(name)
    return env, env.mj_model, mujoco.MjData(env.mj_model)


def test_antfall_is_solvable_by_a_dragged_ant():
    """Issue 5's check that AntFall can be solved at this physics: pushed in, the block
    carries the ant across the chasm to within the success radius of the eval goal."""
    env, m, d = fresh("antfall")
    zs = drag_c(m, d, ANTFALL_PATH)[:, 2]
    assert d.qpos[15] == pytest.approx(8.0, abs=0.05)  # block slid over the chasm
    assert d.qpos[16] == pytest.approx(-4.0, abs=0.05)  # dropped, top flush at z = 4
    assert zs.min() > 3.8  # never fell: the ant crossed at platform height
    distance = np.linalg.norm(d.qpos[:3] - np.asarray(env.eval_goal))
    assert distance < env.success_radius, distance


def test_antfall_needs_the_block():
    """The same pull straight north across the chasm drops the ant in: no success."""
    env, m, d = fresh("antfall")
    zs = drag_c(m, d, (((0.0, 27.0), 500),))[:, 2]
    assert zs.min() < 1.5  # in the chasm, 4 below the platforms
    assert np.linalg.norm(d.qpos[:3] - np.asarray(env.eval_goal)) > env.success_radius


def test_antfall_block_overshoots_its_soft_limit():
    """README, "Blocks": from noisy starts the scripted pull shoves the block past a
    slide of 8.04, where it can hang on the far platform (all 40 starts of
    `experiments/block_drag.py`; here its first 3), the reason the solvability tests
    start noiseless. The noise draws stay within the envs' reset bounds."""
    from experiments.block_drag import drag_from, noisy_starts

    env = envs_mjx.make("antfall")
    for d in noisy_starts(env, 3, seed=0):
        off = np.r_[0:3, 7:15]  # all but the quaternion, which is normalised after the draw
        assert np.abs(d.qpos[off] - env.mj_model.qpos0[off]).max() <= 0.1 + 1e-9
        assert np.linalg.norm(d.qpos[3:7]) == pytest.approx(1.0)
        row = drag_from(env, d)
        assert row["peak_slide"] > 8.04, row


def test_ant_on_its_back_rests_lower_than_upright():
    """`experiments/rest_heights.py`, behind docs/results.md's reading of AntFall's z
    subgoals: at rest on AntFall's platform an ant on its back sits about 0.3 lower than
    an upright one, and it stays on its back without torques."""
    from experiments.rest_heights import POSES, rest_height

    env = envs_mjx.make("antfall")
    (z_up, up_up), (z_back, up_back) = (
        rest_height(env.mj_model, q, 150) for q in (POSES["upright"], POSES["on its back"])
    )
    assert up_up > 0.99 and up_back < -0.9
    assert 0.25 < z_up - z_back < 0.4, (z_up, z_back)
    # 0.27 under the 0.02 box-pair margin of the models before 2026-12-22
    assert z_back - env.layout.height_offset == pytest.approx(0.25, abs=0.01)


def test_antfall_fallen_block_carries_the_ant():
    """The regression behind the solvability check: held by its slide limit alone, the
    1 g block sank 0.7 under the ant and left it in a pit; the floor now holds it flush."""
    m = envs_mjx.make("antfall").mj_model
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    d.qpos[15:17] = [8.0, -4.0]  # block fallen into the chasm
    d.qpos[:3] = [8.0, 16.0, 4.8]  # ant dropped onto it
    mujoco.mj_step(m, d, nstep=5 * 100)
    assert d.qpos[16] == pytest.approx(-4.0, abs=0.03)
    assert d.qpos[2] > 4.2


def drag_mjx(compiled: Compiled, path, seed: int = 0):
    """Drag every env of the batch along ``path`` through the MJX env's compiled step, the
    goal set to the eval goal, from the env's reset's starts of ``seed``; returns the
    final state, each env's lowest torso z and the most contacts within margin in any
    physics step (the env's ``contacts`` metric)."""
    env = compiled.env
    keys = jax.random.split(jax.random.PRNGKey(seed), BATCH)
    state = compiled.reset(keys)
    goal = jnp.broadcast_to(jnp.asarray(env.eval_goal), (BATCH, env.goal_dims))
    state = state.replace(info={**state.info, "goal": goal})
    torso = env.mj_model.body("torso").id
    zero = jnp.zeros((BATCH, env.action_size))
    min_z, most = np.full(BATCH, np.inf), 0.0
    for target, steps in path:
        for _ in range(steps):
            data = state.pipeline_state
            qpos, qvel = np.asarray(data.qpos), np.asarray(data.qvel)
            force = np.stack([drag_force(qpos[i, :2], qvel[i, :2], target) for i in range(BATCH)])
            xfrc = np.zeros(data.xfrc_applied.shape, np.float32)
            xfrc[:, torso, :2] = force
            state = compiled.step(state.replace(pipeline_state=data.replace(xfrc_applied=xfrc)), zero)
            min_z = np.minimum(min_z, np.asarray(state.pipeline_state.qpos[:, 2]))
            most = max(most, float(np.asarray(state.metrics["contacts"]).max()))
    return state, min_z, most


def assert_below_contact_cap(env, most: float) -> None:
    """The scripted solution never fills the env's contact cap: the cap dropped nothing."""
    assert most >= 3  # feet on the ground: the metric counts real contacts
    assert env.config.max_contacts is None or most < env.config.max_contacts, most


@pytest.mark.parametrize("compiled", ["antfall"], indirect=True)
def test_mjx_antfall_is_solvable_by_a_dragged_ant(compiled: Compiled):
    """The dragged-ant path of the C test, in the MJX env itself (its compiled step):
    the env's own success metric turns on at the eval goal, the ant having crossed on
    the block, flush in the chasm. The pull fails from some starts (README, "Blocks":
    the shoved block overshoots its soft slide limit and hangs, and the ant falls
    through the gap it leaves), and which ones differs between CPUs: float32 push
    contacts are chaotic (from the model's initial state it succeeded on the machines of
    2026-12-15 to 2026-12-21 14:06 and failed on an AMD EPYC of 2026-12-21 21:28, the
    block at 9.74). So it drags up to 8 of the env's noisy starts, 4 at a time, and asks
    for one success (in C, 57.5 % of 40 starts cross; 7 of these 8 did on that machine,
    all 4 of the first batch)."""
    crossed = []
    for seed in (0, 1):
        if any(crossed):
            break
        state, min_z, most = drag_mjx(compiled, ANTFALL_PATH, seed=seed)
        assert_below_contact_cap(compiled.env, most)
        qpos = np.asarray(state.pipeline_state.qpos)
        success = np.asarray(state.metrics["success"]) == 1.0
        # a success is a crossing: the ant never dropped below the platforms' top (4)
        # and its block lies flush in the chasm
        assert np.all(min_z[success] > 3.8), min_z
        np.testing.assert_allclose(qpos[success, 16], -4.0, atol=0.05)
        crossed += success.tolist()
    assert any(crossed), crossed


def test_antmaze_is_solvable_by_a_dragged_ant():
    """The scripted route around the U reaches AntMaze's eval goal (C MuJoCo)."""
    env, m, d = fresh("antmaze")
    drag_c(m, d, SOLUTION_PATHS["antmaze"])
    distance = np.linalg.norm(d.qpos[:2] - np.asarray(env.eval_goal))
    assert distance < env.success_radius, distance
    assert d.qpos[1] > 12.0  # it went round the inner wall, not through it


def test_antpush_is_solvable_by_a_dragged_ant():
    """Issue 5's solvability check for AntPush (every member was at 0): the block pushed
    east clears the corridor and the ant reaches the eval goal."""
    env, m, d = fresh("antpush")
    drag_c(m, d, ANTPUSH_PATH)
    assert d.qpos[15] > 7.5  # block x: in the east cell, out of the corridor
    assert abs(d.qpos[16]) < 0.3
    distance = np.linalg.norm(d.qpos[:2] - np.asarray(env.eval_goal))
    assert distance < env.success_radius, distance


def test_antpush_greedy_route_jams_the_block():
    """The trap the task is built around: pulled straight at the goal, the ant shoves the
    block north into the goal corridor and stops short of the success radius."""
    env, m, d = fresh("antpush")
    drag_c(m, d, (((0.0, 19.0), 600),))
    assert d.qpos[16] > 6.0, d.qpos[15:17]  # block y: pushed up into the corridor
    assert np.linalg.norm(d.qpos[:2] - np.asarray(env.eval_goal)) > env.success_radius


@pytest.mark.parametrize("compiled", ["antpush"], indirect=True)
def test_mjx_antpush_is_solvable_by_a_dragged_ant(compiled: Compiled):
    """The AntPush path in the MJX env: its success metric turns on at the eval goal."""
    state, _, most = drag_mjx(compiled, ANTPUSH_PATH)
    assert_below_contact_cap(compiled.env, most)
    qpos = np.asarray(state.pipeline_state.qpos)
    assert np.all(qpos[:, 15] > 7.5), qpos[:, 15:17]
    np.testing.assert_array_equal(np.asarray(state.metrics["success"]), 1.0)


def test_antfall_ant_falls_into_chasm():
    m = envs_mjx.make("antfall").mj_model
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    d.qpos[:2] = [0.0, 16.0]  # over the chasm cell (3, 1)
    mujoco.mj_step(m, d, nstep=5 * 30)
    assert d.qpos[2] < 1.5  # on the floor (z=0) of the chasm, 4 below the platforms
    mujoco.mj_resetData(m, d)  # same drop time on a platform: stays up
    mujoco.mj_step(m, d, nstep=5 * 30)
    assert d.qpos[2] > 4.2


def test_envs_physics_check_runs_its_variants_under_bangbang_torques(capsys):
    """``experiments/envs_physics_check.py``, the flip study's tool: saturated torques are
    exactly +-30, and a tiny run prints one row per variant, the reference's at zero."""
    from experiments import envs_physics_check as check

    rng = np.random.default_rng(0)
    assert set(np.unique(check.random_torques(rng, 4, 5, "bangbang"))) == {-30.0, 30.0}
    uniform = check.random_torques(rng, 4, 5, "uniform")
    assert uniform.shape == (4, 5, 8) and np.all(np.abs(uniform) <= 30) and len(np.unique(uniform)) > 2
    with pytest.raises(ValueError, match="torques"):
        check.random_torques(rng, 1, 1, "gaussian")
    check.main(["--env", "antmaze", "--steps", "3", "--batch", "2", "--torques", "bangbang",
                "--variants", "rk4 (SPEC);euler, iterations 10 ls 10, 10 substeps"])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")][1:]
    assert [r.split("|")[1].strip() for r in rows] == ["rk4 (SPEC)", "euler, iterations 10 ls 10, 10 substeps"]
    assert rows[0].split("|")[2].strip() == "0.000"
    # every ant started at one spot and pushed one way (the block-flip study)
    check.main(["--env", "antpush", "--steps", "2", "--batch", "2", "--start", "0", "2.6",
                "--push", "2", "--push-angle", "90", "--variants", "euler, iterations 10 ls 10"])
    out = capsys.readouterr().out
    assert "push 2.0 N towards 90.0 deg, start (0.0, 2.6)" in out
    travel = float([r for r in out.splitlines() if r.startswith("| euler")][0].split("|")[5])
    assert travel < 0.5  # measured from (0, 2.6), not from the SPEC start 2.6 away
    with pytest.raises(SystemExit):  # a misspelt variant stops it before any rollout
        check.main(["--env", "antmaze", "--variants", "rk4 (SPEC);rk4, ls 3"])
    assert "unknown variants ['rk4, ls 3']" in capsys.readouterr().err


def test_emulated_tf32_matmuls_round_every_dot_and_only_inside_the_block(capsys):
    """The TF32 study's emulation: inside the block every float32 dot (@, jnp.dot, einsum,
    under jit and vmap) multiplies inputs rounded to a 10-bit mantissa; before and after
    it, the same jitted function computes in float32 again (jnp's cached traces of the
    other side are not reused); and the C backend refuses the precision variants."""
    import jax
    import jax.numpy as jnp

    from experiments import envs_physics_check as check

    tf32 = check.round_to_tf32
    assert float(tf32(jnp.float32(1 + 2**-12))) == 1.0  # below the 10th mantissa bit
    assert float(tf32(jnp.float32(1 + 2**-11))) == 1 + 2**-10  # half: away from zero
    assert float(tf32(jnp.float32(-(1 + 2**-10)))) == -(1 + 2**-10)  # TF32 already
    assert tf32(jnp.int32(7)).dtype == jnp.int32
    a = jnp.array([[1 + 2**-12, 2.0]], jnp.float32)
    b = jnp.array([[1.0], [0.0]], jnp.float32)

    def dots(a, b):
        return jnp.stack([(a @ b)[0, 0], jnp.dot(a, b)[0, 0], jnp.einsum("ij,jk->ik", a, b)[0, 0]])

    exact = np.full(3, 1 + 2**-12, np.float32)
    np.testing.assert_array_equal(jax.jit(dots)(a, b), exact)
    with check.emulated_tf32_matmuls():
        np.testing.assert_array_equal(jax.jit(dots)(a, b), np.ones(3))
        np.testing.assert_array_equal(jax.jit(jax.vmap(dots))(a[None], b[None]), np.ones((1, 3)))
    np.testing.assert_array_equal(jax.jit(dots)(a, b), exact)
    assert isinstance(check.matmul_precision("euler, tf32 matmuls"), type(check.emulated_tf32_matmuls()))
    with pytest.raises(SystemExit):
        check.main(["--env", "antmaze", "--variants", "euler, iterations 10 ls 10, tf32 matmuls"])
    assert "need --backend mjx" in capsys.readouterr().err


@pytest.mark.slow
def test_envs_physics_check_mjx_backend_steps_the_same_rollouts_as_c_mujoco():
    """``envs_physics_check.py --backend mjx`` (the line-search study's tool) runs the same
    starts, noise, torques and push through MJX: over 3 control steps, through the reset
    drop onto the floor, its torso path is C MuJoCo's to contact accuracy (the MJX/C
    tests above), and its flip and wall-penetration columns are of the same kind."""
    from experiments import envs_physics_check as check

    rng = np.random.default_rng(0)
    starts = check.starts("antmaze", 2, rng, spread=False)
    noise = rng.uniform(-0.1, 0.1, (2, 15))
    torques = check.random_torques(rng, 2, 3, "uniform")
    pushes = np.array([[2.0, 0.0], [0.0, -2.0]])
    variant = check.VARIANTS["euler, iterations 10 ls 10"]
    c = check.run_variant("c", "antmaze", variant, starts, noise, torques, pushes, 0.0)
    m = check.run_variant_mjx("antmaze", variant, starts, noise, torques, pushes, 0.0)
    assert m["xyz"].shape == c["xyz"].shape == (2, 3, 3)
    np.testing.assert_allclose(m["xyz"], c["xyz"], atol=MJX_C_TOL_FLOOR)
    assert m["upright"].all() and c["upright"].all()
    assert m["pen"].shape == c["pen"].shape == (2,) and np.all(m["pen"] >= 0)


def test_physics_failures_rejects_bad_input_before_compiling():
    from experiments import physics_failures as pf

    for argv, message in ((["--tasks", "antjump"], "unknown Ant task 'antjump'"),
                          (["--tasks", "pointmaze"], "unknown Ant task"),
                          (["--envs", "0"], "must be positive"),
                          (["--steps", "5", "--inject-nan", "5"], r"in \[0, 5\)")):
        with pytest.raises(SystemExit, match=message):
            pf.main(argv)
    with pytest.raises(ValueError, match="ls_iteration"):
        pf.main(["--tasks", "antpush", "--override", "ls_iteration=4"])


@pytest.mark.slow
def test_physics_failures_counts_exactly_the_injected_failures(tmp_path, capsys):
    """``experiments/physics_failures.py``: NaN torques in env 0 at one step of each
    episode give one failed step per episode under both torque kinds, finite
    observations throughout, and the rows in --out as printed."""
    from experiments import physics_failures as pf

    out = tmp_path / "failures.md"
    rows = pf.main(["--tasks", "antpush", "--envs", "3", "--steps", "6", "--seconds", "0",
                    "--inject-nan", "2", "--override", "ls_iterations=4", "--out", str(out)])
    assert [r["torques"] for r in rows] == ["uniform", "bangbang"]
    for r in rows:
        assert (r["episodes"], r["control_steps"]) == (1, 18)
        assert (r["failed_steps"], r["envs_with_failure"], r["obs_finite"]) == (1, 1, True)
    text = out.read_text()
    assert "overrides {'ls_iterations': 4}" in text
    assert [line for line in text.splitlines() if line.startswith("| antpush")] == [
        pf.row_text(r) for r in rows]
