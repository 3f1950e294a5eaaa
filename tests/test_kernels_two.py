"""The fused period-two kernel (``wedgejax.kernels_two``) against the plain path.

The plain path (``jax.vmap`` of :func:`wedgejax.family.analyse`) tabulates ``1/A(rho)`` per point,
solves ``A(rho) = amplitude`` with its full Newton steps, takes ``jacfwd`` of the two-impact map
(59)-(64) on stacked vectors and finds every root of the characteristic polynomial: an independent
computation of the classes. Checked: existence, reason and class point for point on grids that
hold stable, unstable and missing orbits (and marginal ones at e = 1); the spectral radius; the
sweep's block mode against the sweep with the fused kernels off; jit, and no kernel for precision
'mixed' (refused, not silently float32).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wedgejax import kernels_two
from wedgejax import sweep as sw
from wedgejax.family import analyse
from wedgejax.multipliers import Stability

DEG = np.pi / 180
OMEGA, G = 2.0 * np.pi, 9.81
# Around the stable tongue of the (2, 1) and (3, 1) orbits (theta near 42 deg, A of a few degrees).
THETA = np.linspace(36.0, 50.0, 29) * DEG
AMPLITUDE = np.linspace(0.5, 12.0, 47) * DEG


@functools.cache
def _plain_function(n, m):
    return jax.jit(jax.vmap(lambda t, e, a: analyse("rotational", n, m, t, e, a, OMEGA, G), in_axes=(0, None, 0)))


@functools.cache
def plain(n, m, e):
    """The plain path on the grid THETA x AMPLITUDE (one compilation per orbit, one run per e, shared by the tests)."""
    t, a = np.meshgrid(THETA, AMPLITUDE, indexing="ij")
    r = _plain_function(n, m)(t.ravel(), jnp.float64(e), a.ravel())
    out = {k: np.asarray(getattr(r, k)).reshape(t.shape)
           for k in ("exists", "reason", "stability", "spectral_radius")}
    out["multipliers"] = np.asarray(r.multipliers).reshape(t.shape + (-1,))
    return out


@functools.cache
def fused(n, m, e):
    """The fused block kernel (with the radius) on the same grid."""
    out = kernels_two.atlas_kernel("rotational", n, m, radius=True)(THETA, e, AMPLITUDE, OMEGA, G)
    return {k: np.asarray(v) for k, v in out.items()}


def assert_same_classes(out, ref, where=""):
    for k in ("exists", "reason", "stability"):
        np.testing.assert_array_equal(np.asarray(out[k]), ref[k].astype(np.asarray(out[k]).dtype),
                                      err_msg=f"{k} {where}")


def test_covers_only_the_period_two_families():
    assert kernels_two.covers("rotational", 2, 1) and kernels_two.covers("rotational", 3, 1)
    assert not kernels_two.covers("rotational", 1, 1) and not kernels_two.covers("rotational", 3, 2)
    assert not kernels_two.covers("fixed", 2, 1)
    assert kernels_two.atlas_kernel("rotational", 1, 1) is None


@pytest.mark.parametrize("n,m", [(2, 1), (3, 1)])
@pytest.mark.parametrize("e", [0.5, 0.8, 1.0])
def test_classes_equal_plain_path(n, m, e):
    ref, out = plain(n, m, e), fused(n, m, e)
    assert out["stability"].shape == (THETA.size, AMPLITUDE.size)
    assert_same_classes(out, ref)
    classes = set(np.unique(ref["stability"]))
    assert {Stability.UNSTABLE, Stability.NONE} <= classes  # not vacuous
    assert (Stability.MARGINAL if e == 1.0 else Stability.STABLE) in classes
    ex = ref["exists"]
    got = out["spectral_radius"]
    assert np.all(np.isnan(got[~ex]))
    # Same polynomial up to the rounding of two Jacobians; a double root (the whole theta = 45 deg
    # row at e = 1, 1/29 of the grid) is only sqrt(eps)-conditioned, hence the looser maximum.
    rel = np.abs(got[ex] - ref["spectral_radius"][ex]) / ref["spectral_radius"][ex]
    assert np.quantile(rel, 0.95) < 1e-9 and np.max(rel) < 1e-6


def test_sweep_block_mode_equals_the_plain_path():
    """The sweep (block mode: the kernel compiled ahead of time per block) against the plain path per point."""
    atlas = sw.sweep("rotational", 2, 1, THETA, 0.8, AMPLITUDE, state=False, progress=False)
    assert atlas.run.get("mode") == "blocks"
    ref = plain(2, 1, 0.8)
    for k in ("exists", "reason", "stability"):
        np.testing.assert_array_equal(getattr(atlas, k)[:, 0, :], ref[k], err_msg=k)
    np.testing.assert_allclose(atlas.spectral_radius[:, 0, :], ref["spectral_radius"], rtol=1e-6)


def test_sweep_without_the_fused_kernels_is_the_plain_path(monkeypatch):
    """With the fused kernels off the sweep runs the plain path (not the block mode)."""
    monkeypatch.setattr(sw.family, "FUSED_KERNEL", False)
    sw._point_function.cache_clear()
    try:
        assert not sw.family._uses_blocks("rotational", 2, 1, False, False, False, True, "float64")
    finally:
        monkeypatch.undo()
        sw._point_function.cache_clear()
    assert sw.family._uses_blocks("rotational", 2, 1, False, False, False, True, "float64")


def test_point_function_equals_plain_path_and_vmaps():
    """The per-point function, jitted and vmapped over the restitution (one program), against the plain path."""
    point = kernels_two.point_function("rotational", 2, 1, radius=True)
    t, a = np.meshgrid(THETA, AMPLITUDE, indexing="ij")
    both = jax.jit(jax.vmap(lambda e: point(t, e, a, OMEGA, G)))(jnp.array([0.5, 0.8]))
    for i, e in enumerate((0.5, 0.8)):
        assert_same_classes({k: v[i] for k, v in both.items()}, plain(2, 1, e), f"point function, e = {e}")


def test_no_mixed_precision_kernel():
    assert kernels_two.atlas_kernel("rotational", 2, 1, precision="mixed") is None
    with pytest.raises(ValueError, match="precision"):
        kernels_two.atlas_kernel("rotational", 2, 1, precision="half")


def test_right_angled_wedge_double_pair_is_marginal_on_both_paths():
    """At theta = 45 deg the wedge decouples into two equal bouncers: the (2, 1) orbit's two pairs of
    multipliers coincide (a structural double pair). At e = 1, where the pair is on the unit circle,
    the class must be MARGINAL on both paths (not the sign of a rounding-level discriminant), and
    UNSTABLE where it is real off the circle."""
    row = int(np.argmin(np.abs(THETA - 45.0 * DEG)))
    assert abs(THETA[row] - 45.0 * DEG) < 1e-12
    ref = plain(2, 1, 1.0)
    exists = ref["exists"][row]
    mult = ref["multipliers"][row][exists]
    gaps = np.sort(np.abs(mult[:, :, None] - mult[:, None, :]).reshape(len(mult), -1), axis=1)[:, 4]
    assert np.all(gaps < 1e-6)  # after the 4 zeros of the diagonal: the two pairs coincide
    on_circle = np.all(np.abs(np.abs(mult) - 1.0) < 1e-6, axis=1)
    assert 3 <= on_circle.sum() < len(mult)  # both cases occur
    np.testing.assert_array_equal(ref["stability"][row][exists],
                                  np.where(on_circle, Stability.MARGINAL, Stability.UNSTABLE))
    np.testing.assert_array_equal(fused(2, 1, 1.0)["stability"][row], ref["stability"][row].astype(np.int8))
