"""HRAC adjacency: grid, k-step matrix, pair sampling, contrastive loss, training, penalty."""

import jax
import jax.numpy as jnp
import numpy as np

from s3jax.adjacency import (
    AdjacencyGrid,
    Embedding,
    adjacency_penalty,
    contrastive_loss,
    init_adjacency,
    sample_pairs,
    train_embedding,
    update_adjacency,
)

EMBED_PARAMS = jax.jit(Embedding().init)(jax.random.key(0), jnp.zeros(2))


def identity(params, x):
    """psi = identity: distances are plain Euclidean distances (hand-computable)."""
    return x


def test_grid_round_trip_and_clipping():
    grid = AdjacencyGrid(low=(-4.0, -4.0), high=(20.0, 12.0))
    assert grid.shape == (24, 16) and grid.num_cells == 384
    idx = jnp.arange(grid.num_cells)
    round_trip = jax.jit(lambda x: grid.cell_center(grid.cell_index(x)))
    np.testing.assert_array_equal(jax.jit(grid.cell_index)(grid.cell_center(idx)), idx)
    pos = jax.random.uniform(jax.random.key(0), (1000, 3), minval=-4.0, maxval=12.0)
    centre = round_trip(pos)
    assert jnp.all(jnp.abs(centre - pos[:, :2]) <= 0.5 + 1e-5)
    np.testing.assert_allclose(round_trip(jnp.array([0.2, 0.9])), [0.5, 0.5])
    outside = jax.jit(grid.cell_index)(
        jnp.array([[-100.0, -100.0], [100.0, 100.0], [100.0, -100.0]])
    )
    np.testing.assert_array_equal(outside, [0, grid.num_cells - 1, 23 * 16])


def test_update_adjacency_marks_exactly_k_step_pairs():
    n, k = 12, 2
    trajectories = jnp.array([[0, 1, 2, 3, 4, 5], [8, 8, 9, 10, 11, 11]], jnp.int32)
    matrix, visited = update_adjacency(jnp.zeros((n, n), bool), jnp.zeros(n, bool), trajectories, k)
    expected = np.zeros((n, n), bool)
    for row in np.asarray(trajectories):
        for t in range(len(row)):
            for d in range(k + 1):
                if t + d < len(row):
                    expected[row[t], row[t + d]] = expected[row[t + d], row[t]] = True
    np.testing.assert_array_equal(matrix, expected)
    np.testing.assert_array_equal(matrix, matrix.T)
    assert matrix[0, 2] and not matrix[0, 3]  # k = 2 steps apart, not 3
    assert not matrix[5, 8]  # no pair across trajectories
    np.testing.assert_array_equal(visited, np.isin(np.arange(n), np.asarray(trajectories)))
    np.testing.assert_array_equal(jnp.diag(matrix), visited)
    # accumulation keeps old pairs; k beyond the horizon links the whole trajectory
    matrix2, _ = update_adjacency(matrix, visited, jnp.array([[6, 7]], jnp.int32), k=10)
    assert matrix2[6, 7] and matrix2[7, 6] and matrix2[0, 2]


def test_contrastive_loss_by_hand():
    xi = jnp.zeros((4, 2))
    xj = jnp.array([[0.5, 0.0], [0.0, 2.0], [0.2, 0.0], [3.0, 4.0]])
    label = jnp.array([1.0, 1.0, 0.0, 0.0])
    # d = 0.5, 2, 0.2, 5 -> terms 0, 2 - 1 = 1, 1.2 - 0.2 = 1, 0
    np.testing.assert_allclose(contrastive_loss(None, identity, xi, xj, label), 0.5, rtol=1e-6)
    # finite gradient for identical points (d = 0)
    params = Embedding().init(jax.random.key(0), jnp.zeros(2))
    apply = Embedding().apply
    grads = jax.jit(jax.grad(contrastive_loss), static_argnums=1)(
        params, apply, xi, xi, jnp.zeros(4)
    )
    assert all(jnp.all(jnp.isfinite(g)) for g in jax.tree.leaves(grads))


def test_sample_pairs_from_visited_cells():
    grid = AdjacencyGrid(low=(0.0, 0.0), high=(10.0, 1.0))
    traj = jnp.array([[0, 1, 2, 3, 4]], jnp.int32)
    matrix, visited = update_adjacency(jnp.zeros((10, 10), bool), jnp.zeros(10, bool), traj, k=1)
    sample = jax.jit(sample_pairs, static_argnums=(1, 4))
    xi, xj, label = sample(jax.random.key(0), grid, matrix, visited, 4000)
    i, j = grid.cell_index(xi), grid.cell_index(xj)
    assert jnp.all(i <= 4) and jnp.all(j <= 4)  # only visited cells
    np.testing.assert_array_equal(label, matrix[i, j])
    # half forced positives + half uniform (of which ~13/25 adjacent) -> ~0.76 positive
    assert 0.7 < float(label.mean()) < 0.82
    np.testing.assert_allclose(np.bincount(np.asarray(i), minlength=5) / 4000, 0.2, atol=0.03)


def test_training_separates_a_folded_corridor():
    """A U-shaped corridor with a wall down the middle: (x, 0.5) -> (9.5, .) -> (x, 1.5).

    Trajectory neighbours (at most k = 2 steps apart) must end within 1.0, other pairs
    beyond 1.2, including the spatially close pairs across the wall, which the freshly
    initialised embedding puts close together.
    """
    grid = AdjacencyGrid(low=(0.0, 0.0), high=(10.0, 2.0))
    xs = np.arange(10) + 0.5
    xy = jnp.asarray(
        np.concatenate([np.stack([xs, xs * 0 + 0.5], 1), np.stack([xs[::-1], xs * 0 + 1.5], 1)]),
        jnp.float32,
    )
    state = init_adjacency(jax.random.key(0), grid)
    matrix, visited = update_adjacency(state.matrix, state.visited, grid.cell_index(xy)[None], k=2)
    state = state.replace(matrix=matrix, visited=visited)

    gap = np.abs(np.arange(20)[:, None] - np.arange(20)[None])
    adjacent = (gap >= 1) & (gap <= 2)
    t = np.arange(8)
    across_wall = (t, 19 - t)  # (x, 0.5) vs (x, 1.5) for x < 8: 1 unit apart, 4+ steps apart

    def distances(params):
        emb = Embedding().apply(params, xy)
        return jnp.linalg.norm(emb[:, None] - emb[None], axis=-1)

    d0 = distances(state.params)
    assert d0[across_wall].mean() < 1.2 and d0[gap > 2].mean() < 1.2  # not solved at init
    train = jax.jit(train_embedding, static_argnums=(1, 3, 4))
    state, mean_loss = train(state, grid, jax.random.key(1), 300, 64, 2e-4)
    d = distances(state.params)
    assert d[adjacent].mean() < 1.0
    assert d[gap > 2].mean() > 1.2
    assert d[across_wall].mean() > 1.2
    assert 0.0 < float(mean_loss) < 0.1


def test_penalty_zero_within_margin_and_differentiable_outside():
    s = jnp.zeros((3, 2))
    near = jnp.array([[1.0, 0.0], [0.0, -1.1], [0.5, 0.5]])
    assert float(adjacency_penalty(None, identity, s, near)) == 0.0
    far = jnp.array([[3.0, 0.0], [0.0, 0.5], [0.0, 0.0]])
    np.testing.assert_allclose(adjacency_penalty(None, identity, s, far), 20.0 * (3.0 - 1.1) / 3)
    grad = jax.grad(lambda g: adjacency_penalty(None, identity, s, g))(far)
    np.testing.assert_allclose(grad, [[20.0 / 3, 0.0], [0.0, 0.0], [0.0, 0.0]], atol=1e-6)
    # through the real embedding: finite, non-zero gradient in the subgoal
    penalty = jax.jit(
        jax.value_and_grad(lambda g: adjacency_penalty(EMBED_PARAMS, Embedding().apply, s, g))
    )
    value, g = penalty(jnp.full((3, 2), 30.0))
    assert float(value) > 0.0
    assert jnp.all(jnp.isfinite(g)) and jnp.abs(g).sum() > 0


def test_penalty_is_exactly_zero_without_coef_whatever_the_embedding():
    """HIRO (coef 0) never sees an inf or NaN of the embedding it trains but does not use."""
    s = jnp.zeros((3, 2))
    g = jnp.full((3, 2), 30.0)
    broken = jax.tree.map(lambda p: jnp.full_like(p, jnp.nan), EMBED_PARAMS)
    huge = jax.tree.map(lambda p: jnp.full_like(p, 1e30), EMBED_PARAMS)

    def value_and_grad(params, coef):
        return jax.jit(jax.value_and_grad(
            lambda g: adjacency_penalty(params, Embedding().apply, s, g, coef=coef)
        ))(g)

    for params in (broken, huge):
        value, grad = value_and_grad(params, 0.0)
        assert float(value) == 0.0
        np.testing.assert_array_equal(grad, np.zeros((3, 2)))
    value, grad = value_and_grad(broken, 20.0)  # HRAC and S3 surface it
    assert np.isnan(float(value)) and np.isnan(np.asarray(grad)).all()
    # ... and so does the embedding's own loss (a NaN distance is not a distance of 0)
    pairs = jnp.zeros((4, 2)), jnp.ones((4, 2)), jnp.array([1.0, 0.0, 1.0, 0.0])
    assert np.isnan(float(contrastive_loss(broken, Embedding().apply, *pairs)))
    assert np.isfinite(float(contrastive_loss(EMBED_PARAMS, Embedding().apply, *pairs)))
    # a traced coefficient (a population of HIRO and HRAC members) selects per member
    coefs = jnp.array([0.0, 20.0])
    values = jax.vmap(
        lambda c: adjacency_penalty(EMBED_PARAMS, Embedding().apply, s, g, coef=c)
    )(coefs)
    assert float(values[0]) == 0.0
    np.testing.assert_allclose(
        values[1], adjacency_penalty(EMBED_PARAMS, Embedding().apply, s, g), rtol=1e-6
    )
