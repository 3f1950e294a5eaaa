"""The one batch evaluator: padded chunks agree with NumPy on the same points, and compile once."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wedgejax import batch


def _traced_counter():
    """A batched function that counts its traces (one per compiled call shape)."""
    traces = []

    def one(x, y, c):
        return {"s": x * y + c, "v": jnp.stack([x, jnp.sin(y)]), "flag": x > y}

    def batched(x, y, c):
        traces.append(x.shape)
        return jax.vmap(one, in_axes=(0, 0, None))(x, y, c)

    return jax.jit(batched), traces


@pytest.mark.parametrize("count", [1, 7, 16, 17, 53])
def test_apply_equals_numpy_on_the_same_points(count):
    fn, traces = _traced_counter()
    rng = np.random.default_rng(count)
    x, y = rng.normal(size=count), rng.normal(size=count)
    out = batch.apply(fn, (x, y), (0.5,), chunk=16)
    np.testing.assert_allclose(out["s"], x * y + 0.5, rtol=1e-14, atol=1e-15)  # XLA may fuse a multiply-add
    np.testing.assert_allclose(out["v"], np.stack([x, np.sin(y)], axis=-1), rtol=1e-14)
    np.testing.assert_array_equal(out["flag"], x > y)
    assert isinstance(out["s"], np.ndarray) and out["v"].shape == (count, 2) and out["flag"].dtype == bool
    assert traces == [(16,)]  # every length, one compiled shape


def test_smallest_pads_short_lists_to_power_of_two_buckets():
    fn, traces = _traced_counter()
    for count in (3, 5, 8, 9, 16, 100):
        x = np.arange(count, dtype=float)
        out = batch.apply(fn, (x, x + 1.0), (0.0,), chunk=64, smallest=8)
        np.testing.assert_array_equal(out["s"], x * (x + 1.0))
    # 3, 5, 8 share the bucket of 8; 9 and 16 that of 16; 100 > chunk runs in chunks of 64.
    assert traces == [(8,), (16,), (64,)]


def test_empty_input_gives_empty_outputs_without_a_call():
    fn, traces = _traced_counter()
    out = batch.apply(fn, (np.zeros(0), np.zeros(0)), (1.0,), chunk=16)
    assert out["s"].shape == (0,) and out["v"].shape == (0, 2) and out["flag"].dtype == bool
    assert traces == [(16,)]  # traced for the shapes only (eval_shape), never run


def test_tuple_outputs_and_trailing_shapes():
    fn = jax.jit(jax.vmap(lambda u: (u.sum(), u[::-1])))
    u = np.arange(30.0).reshape(15, 2)
    total, flipped = batch.apply(fn, (u,), chunk=4)
    np.testing.assert_array_equal(total, u.sum(axis=1))
    np.testing.assert_array_equal(flipped, u[:, ::-1])


def test_different_lengths_are_refused():
    with pytest.raises(ValueError, match="different lengths"):
        batch.apply(lambda a, b: a, (np.zeros(3), np.zeros(4)), chunk=4)


@pytest.mark.parametrize("count, minimum", [(0, 8), (1, 8), (8, 8), (9, 8), (1000, 8), (5, 16), (17, 16)])
def test_bucket_is_the_next_power_of_two_multiple(count, minimum):
    expected = minimum * 2 ** max(0, int(np.ceil(np.log2(max(count, 1) / minimum))))
    assert batch.bucket(count, minimum) == expected


def test_pad_repeats_the_first_row_and_padded_index_the_last():
    x = np.array([[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(batch.pad(x, 4), [[1, 2], [3, 4], [1, 2], [1, 2]])
    assert batch.pad(x, 1) is x
    np.testing.assert_array_equal(batch.padded_index(10, 13, 6), [10, 11, 12, 12, 12, 12])
    assert batch.round_up(65, 64) == 128 and batch.round_up(64, 64) == 64


def test_pipeline_keeps_order_and_at_most_two_in_flight():
    launched, fetched, in_flight = [], [], []

    def launch(i):
        launched.append(i)
        in_flight.append(len(launched) - len(fetched))
        return i * 10

    def fetch(h):
        fetched.append(h)
        return h + 1

    assert list(batch.pipeline(launch, fetch, range(5))) == [(i, 10 * i + 1) for i in range(5)]
    assert max(in_flight) == 2 and list(batch.pipeline(launch, fetch, [])) == []
