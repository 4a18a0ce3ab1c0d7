"""Ring buffer: wraparound, saturation, FIFO overwrite, sampling, and in-place inserts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from s3jax.replay import replay_add, replay_init, replay_sample

CAPACITY = 10


def _items(start: int, count: int) -> dict:
    """Rows numbered start..start+count-1 (value v in 'r', [v, -v] in 'o')."""
    v = jnp.arange(start, start + count, dtype=jnp.float32)
    return {"o": jnp.stack([v, -v], axis=-1), "r": v}


def _empty():
    return replay_init({"o": jnp.zeros(2), "r": jnp.zeros(())}, CAPACITY)


def test_init_shapes_and_dtypes():
    buf = replay_init({"o": jnp.zeros(2), "i": jnp.zeros((), jnp.int32)}, CAPACITY)
    assert buf.data["o"].shape == (CAPACITY, 2)
    assert buf.data["i"].shape == (CAPACITY,) and buf.data["i"].dtype == jnp.int32
    assert int(buf.size) == 0 and int(buf.insert_index) == 0
    assert buf.capacity == CAPACITY


def test_wraparound_saturation_and_fifo():
    add = jax.jit(replay_add)
    buf = _empty()
    buf = add(buf, _items(0, 4))
    assert (int(buf.size), int(buf.insert_index)) == (4, 4)
    buf = add(buf, _items(4, 4))
    assert (int(buf.size), int(buf.insert_index)) == (8, 8)
    buf = add(buf, _items(8, 4))  # rows 8, 9, then wraps to 0, 1
    assert (int(buf.size), int(buf.insert_index)) == (10, 2)
    np.testing.assert_array_equal(buf.data["r"], [10, 11, 2, 3, 4, 5, 6, 7, 8, 9])
    np.testing.assert_array_equal(buf.data["o"][:, 1], -buf.data["r"])
    buf = add(buf, _items(12, 4))  # oldest rows (2..5) go first
    assert (int(buf.size), int(buf.insert_index)) == (10, 6)
    np.testing.assert_array_equal(buf.data["r"], [10, 11, 12, 13, 14, 15, 6, 7, 8, 9])


def test_insert_of_full_capacity_and_too_many():
    buf = replay_add(_empty(), _items(0, 3))
    buf = replay_add(buf, _items(3, CAPACITY))
    assert int(buf.size) == CAPACITY and int(buf.insert_index) == 3
    np.testing.assert_array_equal(jnp.sort(buf.data["r"]), jnp.arange(3, 13))
    with pytest.raises(ValueError):
        replay_add(buf, _items(0, CAPACITY + 1))


def test_sample_only_filled_rows():
    buf = replay_add(_empty(), _items(1, 3))  # rows 0..2 hold 1, 2, 3; the rest are 0
    batch = jax.jit(replay_sample, static_argnums=2)(buf, jax.random.key(0), 500)
    assert batch["r"].shape == (500,) and batch["o"].shape == (500, 2)
    values = set(np.asarray(batch["r"]).tolist())
    assert values == {1.0, 2.0, 3.0}
    empty_batch = replay_sample(_empty(), jax.random.key(1), 5)
    np.testing.assert_array_equal(empty_batch["r"], 0.0)


def test_sample_uniform_when_full():
    buf = replay_add(replay_add(_empty(), _items(0, 6)), _items(6, 6))
    r = replay_sample(buf, jax.random.key(2), 20000)["r"]
    counts = np.bincount(np.asarray(r, dtype=int), minlength=12)
    assert counts[0] == counts[1] == 0  # overwritten
    assert np.all(np.abs(counts[2:] / 20000 - 0.1) < 0.015)


def test_vmap_over_buffers():
    bufs = jax.vmap(lambda _: _empty())(jnp.arange(3))
    offsets = jnp.arange(3.0) * 100
    items = jax.vmap(lambda s: jax.tree.map(lambda x: x + s, _items(0, 4)))(offsets)
    bufs = jax.vmap(replay_add)(bufs, items)
    np.testing.assert_array_equal(bufs.size, [4, 4, 4])
    np.testing.assert_array_equal(bufs.data["r"][2, :4], [200, 201, 202, 203])


def test_add_is_a_scatter_and_donation_aliases():
    """The only full-size op is the scatter; with donation the output reuses the input buffer."""
    buf, items = _empty(), _items(0, 3)
    jaxpr = jax.make_jaxpr(replay_add)(buf, items).jaxpr
    full = [
        e
        for e in jaxpr.eqns
        if any(getattr(v.aval, "shape", ())[:1] == (CAPACITY,) for v in e.outvars)
    ]
    assert full and all(e.primitive.name == "scatter" for e in full)

    add = jax.jit(replay_add, donate_argnums=0)
    hlo = add.lower(buf, items).compile().as_text()
    assert "input_output_alias" in hlo
    assert not any(" copy(" in line and f"[{CAPACITY}" in line for line in hlo.splitlines())
    pointer = buf.data["o"].unsafe_buffer_pointer()
    new = add(buf, items)
    assert new.data["o"].unsafe_buffer_pointer() == pointer
