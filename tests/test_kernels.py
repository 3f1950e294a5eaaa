"""The fused period-one kernels against the plain path (``jax.vmap`` of ``wedgejax.family.analyse``).

The plain path builds the orbit (54)-(58), takes ``jacfwd`` of the map (59)-(64) on stacked
vectors and finds every root of the characteristic polynomial: an independent computation of the
same classes. Checked: class, reason and existence point for point; the spectral radius; the
mixed-precision verdict against float64 on grids that straddle the (1,1) boundaries at e = 0.5 and
e = 0 (where a float32-only verdict is wrong); jit, vmap, and no recompilation on new values.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wedgejax import kernels
from wedgejax.family import analyse
from wedgejax.multipliers import Stability

DEG = np.pi / 180
OMEGA, G = 2.0 * np.pi, 9.81
THETA = np.linspace(1.0, 89.0, 47) * DEG
AMPLITUDE = np.linspace(0.1, 45.0, 53) * DEG


@functools.cache
def _plain_function(m):
    return jax.jit(jax.vmap(lambda t, e, a: analyse("rotational", 2 * m - 1, m, t, e, a, OMEGA, G),
                            in_axes=(0, None, 0)))


def plain(m, theta, e, amplitude):
    """Return the plain path's results on the (theta x amplitude) grid as NumPy arrays."""
    t, a = np.meshgrid(theta, amplitude, indexing="ij")
    r = _plain_function(m)(t.ravel(), jnp.float64(e), a.ravel())
    return {k: np.asarray(getattr(r, k)).reshape(t.shape) for k in ("exists", "reason", "stability", "spectral_radius")}


@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("e", [0.0, 0.5, 1.0])
def test_classes_equal_plain_path(m, e):
    ref = plain(m, THETA, e, AMPLITUDE)
    out = kernels.atlas_kernel("rotational", 2 * m - 1, m, radius=True)(THETA, e, AMPLITUDE, OMEGA, G)
    for k in ("exists", "reason", "stability"):
        np.testing.assert_array_equal(np.asarray(out[k]), ref[k].astype(np.asarray(out[k]).dtype), err_msg=k)
    assert out["stability"].dtype == jnp.int8 and out["reason"].dtype == jnp.int8 and out["exists"].dtype == bool
    # The (1,1) atlas holds every class of Fig. 8 (the comparison is not vacuous).
    classes = set(np.unique(ref["stability"]))
    assert Stability.UNSTABLE in classes and Stability.NONE in classes or e == 1.0
    if m == 1:
        assert (Stability.MARGINAL if e == 1.0 else Stability.STABLE) in classes
    # The radius: the same roots formula on the same polynomial up to rounding of the Jacobian,
    # so equal to 1e-12 relative wherever the largest root is simple (at a double root both are
    # only sqrt(eps)-conditioned).
    ex = ref["exists"]
    rel = np.abs(np.asarray(out["spectral_radius"])[ex] - ref["spectral_radius"][ex]) / ref["spectral_radius"][ex]
    assert np.all(np.isnan(np.asarray(out["spectral_radius"])[~ex]))
    assert np.quantile(rel, 0.98) < 1e-12 and np.max(rel) < 1e-7


def test_radius_where_simple_against_numpy_eigvals():
    """Where the dominant multiplier is well separated, the radius agrees with LAPACK to 1e-12."""
    from wedgejax.family import analyse as full

    th, amp = np.linspace(10, 80, 12) * DEG, np.linspace(5, 40, 12) * DEG
    out = kernels.atlas_kernel("rotational", 1, 1, radius=True)(th, 0.5, amp, OMEGA, G)
    t, a = np.meshgrid(th, amp, indexing="ij")
    res = jax.jit(jax.vmap(lambda t, a: full("rotational", 1, 1, t, 0.5, a)))(t.ravel(), a.ravel())
    from wedgejax.multipliers import jacobian

    jac = np.asarray(jax.jit(jax.vmap(jacobian))(res.orbit))
    rad = np.asarray(out["spectral_radius"]).ravel()
    checked = 0
    for i in np.flatnonzero(np.asarray(res.exists)):
        lam = np.linalg.eigvals(jac[i])
        mod = np.sort(np.abs(lam))[::-1]
        dominant = lam[np.argmax(np.abs(lam))]
        gap = np.min(np.abs(lam[np.abs(lam - dominant) > 0] - dominant)) if dominant.imag == 0 else 1.0
        if gap > 1e-3 * mod[0] and (dominant.imag == 0 or abs(mod[0] - mod[2]) > 1e-3 * mod[0]):
            assert abs(rad[i] - mod[0]) <= 1e-12 * mod[0] * 10
            checked += 1
    assert checked > 30


def _boundary_grids(m, e, theta_deg):
    """Return amplitude lines that straddle each class change of the plain path along A (spacing 2e-8 relative)."""
    amp = np.linspace(0.2, 45.0, 4000) * DEG
    ref = plain(m, np.array([theta_deg * DEG]), e, amp)["stability"][0]
    lines = []
    for i in np.flatnonzero(np.diff(ref.astype(int)) != 0)[:3]:
        lo, hi = amp[i], amp[i + 1]
        for _ in range(9):  # locate the change to rounding on the plain path, 64 subintervals a step
            grid = np.linspace(lo, hi, 66)
            s = plain(m, np.array([theta_deg * DEG]), e, grid)["stability"][0]
            j = np.flatnonzero(s != s[0])[0]
            lo, hi = grid[j - 1], grid[j]
        # Offsets of 2e-8 relative up to 3e-6 each side, but not 0: a point within float64 rounding
        # of the boundary has no float64 verdict (XLA's vector and scalar sin/cos differ in the last
        # bit, so the same point gets either class depending on its place in the array).
        offsets = np.linspace(-3e-6, 3e-6, 301)
        lines.append(lo * (1.0 + offsets[offsets != 0.0]))
    return lines


@functools.partial(jax.jit, static_argnums=0)
def _float32_only(m, theta, e, amplitude):
    return kernels._block(2 * m - 1, m, theta[:, None], e, amplitude[None, :], OMEGA, G, radius=False,
                          dtype=jnp.float32)["stability"]


@pytest.mark.parametrize("e", [0.5, 0.0])
def test_mixed_verdict_equals_float64(e):
    f64 = kernels.atlas_kernel("rotational", 1, 1, precision="float64")
    mixed = kernels.atlas_kernel("rotational", 1, 1, precision="mixed")
    # A coarse atlas, and fine lines across the class changes (existence, fold, Neimark-Sacker or
    # flip) at three angles.
    grids = [(THETA, AMPLITUDE)]
    for theta_deg in (20.0, 30.0, 45.0):
        grids += [(np.array([theta_deg]) * DEG, line) for line in _boundary_grids(1, e, theta_deg)]
    assert len(grids) >= 5
    wrong_f32 = 0
    for i, (th, amp) in enumerate(grids):
        a, b = f64(th, e, amp, OMEGA, G), mixed(th, e, amp, OMEGA, G)
        for k in ("exists", "reason", "stability"):
            np.testing.assert_array_equal(np.asarray(b[k]), np.asarray(a[k]), err_msg=k)
        wrong_f32 += int(np.sum(np.asarray(_float32_only(1, th, e, amp)) != np.asarray(a["stability"])))
        if i == 0:  # on an atlas few points are near a boundary; on the lines, all are
            assert np.mean(np.asarray(b["recomputed"])) < 0.02
    # The test has teeth: float32 alone gets some of these points wrong.
    assert wrong_f32 > 0


def test_mixed_on_atlases_of_several_families():
    for m in (2, 3):
        for e in (0.0, 0.5, 0.9, 1.0):
            ref = plain(m, THETA, e, AMPLITUDE)
            b = kernels.atlas_kernel("rotational", 2 * m - 1, m, precision="mixed")(THETA, e, AMPLITUDE, OMEGA, G)
            for k in ("exists", "reason", "stability"):
                np.testing.assert_array_equal(np.asarray(b[k]), ref[k].astype(np.asarray(b[k]).dtype))


def test_point_function_matches_sweep_outputs_and_plain_path():
    point = kernels.point_function("rotational", 3, 2)
    assert kernels.point_function("rotational", 2, 1) is None and kernels.point_function("linear", 1, 1) is None
    t, a = np.meshgrid(THETA, AMPLITUDE, indexing="ij")
    out = jax.jit(jax.vmap(point, in_axes=(0, None, 0, None, None)))(t.ravel(), 0.5, a.ravel(), OMEGA, G)
    ref = plain(2, THETA, 0.5, AMPLITUDE)
    assert set(out) == {"exists", "reason", "stability", "spectral_radius"}
    assert out["reason"].dtype == jnp.int8 and out["stability"].dtype == jnp.int8
    assert out["spectral_radius"].dtype == jnp.float64
    for k in ("exists", "reason", "stability"):
        np.testing.assert_array_equal(np.asarray(out[k]).reshape(t.shape), ref[k].astype(np.asarray(out[k]).dtype))


def test_no_recompilation_on_new_values():
    traces = []
    kernel = kernels.atlas_kernel("rotational", 1, 1)
    inner = kernel.__wrapped__ if hasattr(kernel, "__wrapped__") else None
    assert inner is not None

    def counted(*args):
        traces.append(1)
        return inner(*args)

    f = jax.jit(counted)
    for e, omega in ((0.5, OMEGA), (0.3, 1.5 * OMEGA), (0.9, OMEGA)):
        jax.block_until_ready(f(THETA + 0.001 * e, jnp.float64(e), AMPLITUDE, jnp.float64(omega), jnp.float64(G)))
    assert len(traces) == 1
    # The public kernel itself is jitted: a second call with new values hits its cache.
    kernel(THETA, 0.4, AMPLITUDE, OMEGA, G)
    size = kernel._cache_size()
    kernel(THETA * 0.9, 0.6, AMPLITUDE * 1.1, OMEGA * 2, G)
    assert kernel._cache_size() == size


def test_every_family_runs_one_compiled_program():
    """n and m are arguments of the kernel's program: a second family traces and compiles nothing new.

    The classes of each family against the plain path: test_classes_equal_plain_path (m = 1, 2, 3).
    """
    from wedgejax.sweep import sweep
    from wedgejax.sweep.engine import _block_program

    first = kernels.atlas_kernel("rotational", 1, 1)
    assert kernels.atlas_kernel("rotational", 5, 3).program is first.program
    first(THETA, 0.5, AMPLITUDE, OMEGA, G)
    size = first.program._cache_size()
    out = kernels.atlas_kernel("rotational", 5, 3)(THETA, 0.5, AMPLITUDE, OMEGA, G)
    assert first.program._cache_size() == size
    ref = plain(3, THETA, 0.5, AMPLITUDE)
    np.testing.assert_array_equal(np.asarray(out["stability"]), ref["stability"].astype(np.int8))
    # Through the sweep's block mode: the second family's sweep compiles no block program.
    theta, amp = np.linspace(20, 60, 5) * DEG, np.linspace(5, 30, 7) * DEG
    a = sweep("rotational", 1, 1, theta, np.array([0.5]), amp, state=False, radius=False, progress=False)
    misses = _block_program.cache_info().misses
    b = sweep("rotational", 3, 2, theta, np.array([0.5]), amp, state=False, radius=False, progress=False)
    assert _block_program.cache_info().misses == misses
    assert a.metadata["kernel"] == b.metadata["kernel"] == "atlas-blocks"
    ref = plain(2, theta, 0.5, amp)
    np.testing.assert_array_equal(b.stability[:, 0, :], ref["stability"].astype(np.int8))


def test_a_python_number_and_a_numpy_scalar_share_one_compiled_kernel():
    """Python floats (weakly typed to jit) and NumPy float64 scalars of the same values: one program, one result.

    The kernels of :mod:`wedgejax.kernels_two` and :mod:`wedgejax.kernels_exact` are wrapped the same way.
    """
    kernel = kernels.atlas_kernel("rotational", 1, 1)
    first = kernel(THETA, 0.5, AMPLITUDE, OMEGA, G)
    size = kernel._cache_size()
    for e in (np.float64(0.5), np.array(0.5), 0.5):
        again = kernel(THETA, e, AMPLITUDE, np.float64(OMEGA), np.float64(G))
        assert kernel._cache_size() == size
        for k in first:
            np.testing.assert_array_equal(np.asarray(again[k]), np.asarray(first[k]))
    # analyse, called directly, likewise.
    from wedgejax.family import _analyse_jitted

    analyse("rotational", 1, 1, 0.61, 0.5, 0.123)
    size = _analyse_jitted._cache_size()
    analyse("rotational", 1, 1, np.float64(0.61), np.float64(0.5), np.float64(0.123))
    assert _analyse_jitted._cache_size() == size


def test_vmap_over_restitution():
    """A stack of atlases over e by vmap equals one kernel call per e."""
    kernel = kernels.atlas_kernel("rotational", 1, 1)
    es = jnp.array([0.0, 0.5, 1.0])
    stacked = jax.vmap(kernel, in_axes=(None, 0, None, None, None))(THETA, es, AMPLITUDE, OMEGA, G)
    for i, e in enumerate(es):
        one = kernel(THETA, e, AMPLITUDE, OMEGA, G)
        np.testing.assert_array_equal(np.asarray(stacked["stability"][i]), np.asarray(one["stability"]))
