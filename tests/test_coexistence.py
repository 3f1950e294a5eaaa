"""Every orbit of a family at one drive (wedgejax.coexistence) and the sweep's coexistence counts.

Independent references: the map itself (fixed points by wedgejax.models.iterate, and Newton on the
map from many seeds at the shared drive of the linear wedge, deduplicated), a dense NumPy scan of
A(rho) against A written out from (44)-(53) here, and orbit_stability of each orbit.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wedgejax import coexistence as cx
from wedgejax.models import iterate
from wedgejax.multipliers import Stability, orbit_stability
from wedgejax.orbits import find_orbit, steady_state
from wedgejax.params import State

DEG = np.pi / 180
OMEGA, G = 2 * np.pi, 9.81

# (theta, e, amplitude) of the rotational (2, 1) family: Fig. 11's stable set, past the second
# fold (4 roots of A(rho) near the pole; 2 of them the family's), below the fold (none), the square wedge.
ROT_POINTS = np.array([(43 * DEG, 0.5, 7.5 * DEG), (43 * DEG, 0.7, 4.5 * DEG), (45.5 * DEG, 0.5, 8.8 * DEG),
                       (41 * DEG, 0.5, 5.0 * DEG), (np.pi / 4, 0.5, 8.8 * DEG), (44 * DEG, 0.7, 8.5 * DEG)])


def eqx_check(reference, value):
    """Return ``reference``, or -1 where ``value`` (count_stable's) differs from it (fails the count checks)."""
    return jnp.where(reference == value, reference, -1)


@functools.cache
def evaluate(model, n, m):
    """One compiled function per family: the orbits, their images under the map, classes by orbit_stability.

    The counts here are the reference: the valid orbits, and those orbit_stability calls stable;
    :func:`wedgejax.coexistence.count_stable` (what the sweep stores) is compared with them below.
    """

    def point(theta, e, amplitude):
        fo = cx.family_orbits(model, n, m, theta, e, amplitude, OMEGA, G)
        k = fo.orbit.period
        nxt, _ = jax.vmap(lambda o: iterate(o.state, o.params, k))(fo.orbit)
        classes = jax.vmap(lambda o: orbit_stability(o).stability)(fo.orbit)
        count = jnp.sum(fo.valid)
        stable = jnp.sum(fo.valid & (classes == Stability.STABLE))
        if n == 2 * m - 1:  # cheap to compile here; the period-two count_stable is the sweep test's
            got = cx.count_stable(model, n, m, theta, e, amplitude, OMEGA, G)
            count, stable = eqx_check(count, got[0]), eqx_check(stable, got[1])
        return fo, count, stable, nxt.vector(), classes

    return jax.jit(jax.vmap(point))


def run(model, n, m, points):
    out = evaluate(model, n, m)(*(jnp.asarray(points[:, i]) for i in range(3)))
    return jax.tree.map(np.asarray, out)


def relative_residual(x, y):
    diff = y - x
    diff[..., 3] = np.angle(np.exp(1j * diff[..., 3]))
    scale = np.max(np.abs(x[..., :3]), axis=-1, keepdims=True)
    return np.max(np.abs(diff) / np.concatenate([np.repeat(scale, 3, -1), np.full(scale.shape, np.pi)], -1), -1)


def check_orbits(fo, nxt, classes, count, stable):
    """Valid entries first, fixed points of the map to 1e-10, pairwise distinct states; padding NaN, class NONE."""
    x = np.asarray(fo.orbit.state.vector())
    for i in range(x.shape[0]):
        v = fo.valid[i]
        assert np.all(v[: v.sum()])  # valid entries first
        assert np.max(relative_residual(x[i][v], nxt[i][v]), initial=0.0) < 1e-10
        assert np.all(np.isnan(x[i][~v]))
        xs = x[i][v]
        for a in range(len(xs)):
            for b in range(a):
                assert np.max(relative_residual(xs[a], xs[b])) > 1e-6  # distinct states
        assert np.all(classes[i][~v] == Stability.NONE)


def scan_roots(kind, n, m, theta, e, amplitude):
    """NumPy: the roots of A(rho) = A with 2m - 2 < (2m - 1) rho < 2m, by sign changes on a dense grid."""
    k = 2 * m - 1
    u = np.linspace(k - 1 + 1e-6, k + 1 - 1e-6, 400001)
    u = u[np.abs(u - k) > 1e-6]
    a2 = np.tan(theta) ** 2
    q = u / (2 * n)
    scale = n * np.pi * G / OMEGA
    vn_r, vn_l = scale * ((a2 - 1) * q + 1) / a2, scale * ((1 - a2) * q + a2) / a2
    r = G * (1 + a2) / (4 * a2) * (np.pi / OMEGA) ** 2 * u * (2 * n - u)
    c = np.tan(theta) / ((1 + e) * r * OMEGA) if kind == "rotational" else np.sin(theta) / ((1 + e) * OMEGA)
    k_r, k_l, delta = c * (vn_r - e * vn_l), c * (vn_l - e * vn_r), np.pi * (u - k)
    f = np.sqrt(k_r**2 + k_l**2 - 2 * k_r * k_l * np.cos(delta)) / np.abs(np.sin(delta)) - amplitude
    same_piece = (u[:-1] < k) == (u[1:] < k)
    return int(np.sum(same_piece & ((f[:-1] < 0) != (f[1:] < 0))))


def test_rotational_period_two_every_root_is_a_fixed_point_and_the_count_is_the_scan():
    fo, count, stable, nxt, classes = run("rotational", 2, 1, ROT_POINTS)
    check_orbits(fo, nxt, classes, count, stable)
    for i, (theta, e, amplitude) in enumerate(ROT_POINTS):
        roots = scan_roots("rotational", 2, 1, theta, e, amplitude)
        # rho = 1 with both phase signs on the square wedge, where the arccos argument (53) is below 1:
        # (1 - e) tan(theta) / ((1 + e) R omega A) (vn_r = vn_l there), R of (51) at u = 1.
        a2 = np.tan(theta) ** 2
        r = G * (1 + a2) / (4 * a2) * (np.pi / OMEGA) ** 2 * 3
        vn = 2 * np.pi * G / OMEGA * ((a2 - 1) / 4 + 1) / a2
        square = i == 4 and np.tan(theta) * (1 - e) * vn / ((1 + e) * r * OMEGA * amplitude) < 1
        assert count[i] == roots + (2 if square else 0)
    assert scan_roots("rotational", 2, 1, *ROT_POINTS[4]) == 2 and count[4] == 4
    assert count[3] == 0 and stable[3] == 0  # below the fold
    assert stable[0] == 1 and stable[1] == 1  # Fig. 11's stable orbit, alone
    assert count[2] == 2 and count[0] == 2
    assert np.any(fo.orbit.state.phase[4][fo.valid[4]] < 0) and np.any(fo.orbit.state.phase[4][fo.valid[4]] > 0)


def test_period_one_both_phase_signs_verified_on_the_map():
    """Rotational (1, 1): the principal arccos and -arccos, each a fixed point with its own offsets."""
    points = np.array([(40 * DEG, 0.5, 30 * DEG), (35 * DEG, 0.7, 10 * DEG), (40 * DEG, 0.5, 1 * DEG)])
    fo, count, stable, nxt, classes = run("rotational", 1, 1, points)
    check_orbits(fo, nxt, classes, count, stable)
    assert list(count) == [2, 2, 0]  # the last is below the minimum amplitude (58)
    phase = fo.orbit.state.phase
    np.testing.assert_allclose(phase[:2, 0], -phase[:2, 1], rtol=1e-12)
    assert np.all(phase[:2, 0] > 0)
    # The cosine condition of (58) for both: cos(phi) = (1 - e)/(1 + e) 2 tan(theta) / (pi A).
    c = (1 - points[:2, 1]) / (1 + points[:2, 1]) * 2 * np.tan(points[:2, 0]) / (np.pi * points[:2, 2])
    np.testing.assert_allclose(np.cos(phase[:2, :2]), np.stack([c, c], -1), rtol=1e-10)
    np.testing.assert_allclose(fo.orbit.params.phi_right[:2, :2], phase[:2, :2], rtol=1e-12)


def newton_orbits(params, n, m, k, shape_rho):
    """Newton on the map (tie_offsets=False) from a grid of seeds; return the distinct orbits of the (n, m) family."""
    theta = float(params.theta)
    seeds = []
    for rho in shape_rho:
        st = steady_state(n, m, rho, theta, OMEGA, G)
        for phase in np.linspace(-np.pi, np.pi, 16, endpoint=False):
            for dv in (0.97, 1.03):
                seeds.append([float(st.vr), float(st.vn_right) * dv, float(st.r), phase])
    seeds = jnp.asarray(seeds)
    found = jax.jit(jax.vmap(lambda s: find_orbit(params, State.from_vector(s), k, tie_offsets=False)))(seeds)
    ok = np.asarray(found.exists)
    x = np.asarray(found.state.vector())[ok]
    times = np.asarray(found.flight_times)[ok]
    # The (n, m) family: n drive periods per two impacts, right-to-left flight in (2m - 2, 2m) half periods.
    u = times[:, 0] * OMEGA / np.pi
    periods = times.sum(-1) * OMEGA / (2 * np.pi) * (2 / k)  # drive periods per two impacts
    keep = (np.abs(periods - n) < 1e-8) & (u > 2 * m - 2) & (u < 2 * m)
    distinct = []
    for xi in x[keep]:
        if all(np.max(relative_residual(xi, xj)) > 1e-6 for xj in distinct):
            distinct.append(xi)
    return np.array(distinct)


@pytest.mark.parametrize("n, m, theta_deg, e, amplitude", [(2, 1, 43.0, 0.5, 0.5), (1, 1, 40.0, 0.5, 0.5)])
def test_linear_counts_equal_newton_from_many_seeds_at_the_shared_drive(n, m, theta_deg, e, amplitude):
    """The linear wedge has one drive for all its orbits: Newton from many seeds finds exactly the family's."""
    fo, count, stable, nxt, classes = run("linear", n, m, np.array([(theta_deg * DEG, e, amplitude)]))
    check_orbits(fo, nxt, classes, count, stable)
    params = jax.tree.map(lambda v: v[0, 0], fo.orbit.params)  # the one drive
    k = 1 if n == 2 * m - 1 else 2
    rho = np.linspace(0.05, 1.95, 12) if k == 2 else np.array([1.0])
    brute = newton_orbits(params, n, m, k, rho)
    assert count[0] == len(brute) and count[0] >= 2
    mine = np.asarray(fo.orbit.state.vector())[0][fo.valid[0]]
    for xb in brute:  # each Newton orbit is one of the family's
        assert min(np.max(relative_residual(xb, xm)) for xm in mine) < 1e-8


def test_sweep_coexistence_arrays_equal_the_point_function_and_survive_save_load(tmp_path, capsys):
    """``wedgejax sweep --coexistence`` writes the counts; they equal the point function's; save/load keeps them."""
    from wedgejax.cli import main
    from wedgejax.sweep import family as sweep_family
    from wedgejax.sweep import load, load_atlas, save_atlas, sweep, sweep_key

    out = tmp_path / "atlas.npz"
    assert main(["sweep", "--model", "rotational", "--n", "2", "--m", "1", "--theta", "43:45.5:2", "--e", "0.5",
                 "--amplitude", "7.5:8.8:3", "--no-state", "--coexistence", "--quiet", "--out", str(out)]) == 0
    theta, e, amp = np.deg2rad([43.0, 45.5]), np.array([0.5]), np.deg2rad(np.linspace(7.5, 8.8, 3))
    # The same sweep from Python: its key matches the file's, so it is loaded, not recomputed.
    atlas = sweep("rotational", 2, 1, theta, e, amp, coexistence=True, progress=False, out=out, state=False)
    assert atlas.run["loaded_from"] == str(out)
    assert atlas.orbits.dtype == np.int8 and atlas.stable_orbits.dtype == np.int8
    assert atlas.orbits.shape == (2, 1, 3)
    grid = np.array([(t, e[0], a) for t in theta for a in amp])  # 6 points: the compiled shape of ROT_POINTS
    _, count, stable, _, _ = run("rotational", 2, 1, grid)
    np.testing.assert_array_equal(atlas.orbits.ravel(), count)
    np.testing.assert_array_equal(atlas.stable_orbits.ravel(), stable)
    assert count.max() >= 2 and stable.max() == 1
    assert np.all(atlas.stable_orbits[atlas.stable] >= 1)  # the default orbit is one of them
    # The file was swept in blocks (the tabulation of A(rho) once per theta row); point by point
    # (map_grid, every coordinate batched) gives every array the same.
    assert atlas.metadata["kernel"] == "atlas-blocks"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sweep_family, "BLOCK_MODE", False)
        points = sweep("rotational", 2, 1, theta, e, amp, coexistence=True, progress=False, state=False)
    assert "kernel" not in points.metadata or points.metadata["kernel"] != "atlas-blocks"
    for name in ("exists", "reason", "stability", "orbits", "stable_orbits"):
        np.testing.assert_array_equal(getattr(points, name), getattr(atlas, name), err_msg=name)
    np.testing.assert_allclose(points.spectral_radius, atlas.spectral_radius, rtol=1e-12)
    f = load(out)
    np.testing.assert_array_equal(f["orbits"], atlas.orbits)
    np.testing.assert_array_equal(f["stable_orbits"], atlas.stable_orbits)
    with np.load(out) as z:  # the old names are all there, the new ones beside them
        assert {"exists", "stable", "stability", "reason", "spectral_radius", "metadata", "orbits",
                "stable_orbits"} <= set(z.files)
    # A file without the counts (an older sweep, or one without the flag) still loads, with None.
    save_atlas(tmp_path / "plain.npz", atlas._replace(orbits=None, stable_orbits=None))
    assert load_atlas(tmp_path / "plain.npz").orbits is None
    assert "orbits" not in load(tmp_path / "plain.npz").data
    # The flag is part of the key; without it the key is what it was.
    args = ("rotational", 2, 1, theta, e, amp, 2 * np.pi, 9.81, 8, False, False)
    assert sweep_key(*args, True) != sweep_key(*args) == sweep_key(*args, False)


def test_unsupported_model_is_refused():
    from wedgejax.sweep import SweepError, sweep

    with pytest.raises(ValueError):
        cx.family_orbits("ball", 1, 1, 0.7, 0.5, 0.1)
    with pytest.raises(SweepError):
        sweep("ball", 1, 1, 0.7, 0.5, 0.1, coexistence=True, progress=False)

