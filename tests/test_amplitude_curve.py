"""A(rho) of the period-two families, every phase branch, folds, and the default (paper's) branch.

Independent references: the two-impact map itself (fixed points, Newton on the map, central finite
differences of its Jacobian), the cosine conditions (53)/(24) and the phase relation checked over
all four arccos sign combinations in NumPy, a dense NumPy scan of A(rho), and the old solve of (52)
(principal arccos, bracketing on 512 samples of rho) re-implemented in NumPy.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import central_difference_jacobian

import wedgejax.amplitude_curve as ac
from wedgejax import orbits as ob
from wedgejax.models import iterate
from wedgejax.multipliers import STABILITY_LABELS, jacobian, orbit_stability, return_map
from wedgejax.newton import wrap_angle
from wedgejax.reasons import Reason

DEG = np.pi / 180
OMEGA, G = 2 * np.pi, 9.81

# One compiled function per entry point, reused by every test.
AMPLITUDE = jax.jit(jax.vmap(ac.amplitude_of_rho, (None, None, None, 0, None, None)), static_argnums=(0, 1, 2))
ORBIT = {kind: jax.jit(jax.vmap(fn, (None, None, 0, 0, 0, None, None, 0)), static_argnums=(0, 1))
         for kind, fn in (("rotational", ob.rotational_orbit), ("linear", ob.linear_orbit))}
DEFAULT = jax.jit(jax.vmap(ob.rotational_orbit, (None, None, 0, None, 0)), static_argnums=(0, 1))
ALL = jax.jit(ac.all_period_two, static_argnums=(0, 1, 2), static_argnames=("max_roots",))
FOLD = jax.jit(ac.paper_branch_fold, static_argnums=(0, 1, 2))
TURNING = jax.jit(ac.turning_points, static_argnums=(0, 1, 2), static_argnames=("max_points",))
STABILITY = jax.jit(orbit_stability)
JACOBIAN = jax.jit(jacobian)
FIND = jax.jit(jax.vmap(lambda params, seed: ob.find_orbit(params, seed, 2)))
TIED_RESIDUAL = jax.jit(lambda x, params: ob.orbit_residual(x, params, 2, True))
RETURN_MAP = jax.jit(lambda x, orbit: return_map(orbit)(x))
RHO = jax.jit(lambda a: ac.paper_branch_rho("rotational", 2, 1, 43 * DEG, 0.5, a)[0])
FOLD_AMPLITUDE = jax.jit(lambda theta: ac.paper_branch_fold("rotational", 2, 1, theta, 0.5)[1])


def residuals(orbits):
    """Return the relative fixed-point residuals of ``P^2(x) - x`` (batched orbits), phase wrapped."""
    nxt, _ = jax.vmap(lambda o: iterate(o.state, o.params, 2))(orbits)
    x, y = np.asarray(orbits.state.vector()), np.asarray(nxt.vector())
    diff = y - x
    diff[..., 3] = np.asarray(wrap_angle(diff[..., 3]))
    scale = np.max(np.abs(x[..., :3]), axis=-1, keepdims=True)
    return np.max(np.abs(diff) / np.concatenate([np.broadcast_to(scale, scale.shape[:-1] + (3,)),
                                                np.full(scale.shape, np.pi)], -1), axis=-1)


def arguments(kind, rho, theta, e, amplitude):
    """NumPy: the cosines of (53) (rotational) or (24) (linear), and delta = omega dt_r + pi, for (2, 1)."""
    a2 = np.tan(theta) ** 2
    q = rho / 4
    scale = 2 * np.pi * G / OMEGA
    vn_r, vn_l = scale * ((a2 - 1) * q + 1) / a2, scale * ((1 - a2) * q + a2) / a2
    r = G * (1 + a2) / (4 * a2) * (np.pi / OMEGA) ** 2 * rho * (4 - rho)
    if kind == "rotational":
        k = np.tan(theta) / ((1 + e) * r * amplitude * OMEGA)
    else:
        k = np.sin(theta) / ((1 + e) * amplitude * OMEGA)
    return k * (vn_r - e * vn_l), k * (vn_l - e * vn_r), rho * np.pi + np.pi


def best_sign_combination(kind, rho, theta, e, amplitude):
    """NumPy: min over the four arccos branches of |phi_l - phi_r - delta| (mod 2 pi)."""
    c_r, c_l, delta = arguments(kind, rho, theta, e, amplitude)
    p_r, p_l = np.arccos(np.clip(c_r, -1, 1)), np.arccos(np.clip(c_l, -1, 1))
    best = np.inf
    for s_r in (1, -1):
        for s_l in (1, -1):
            best = np.minimum(best, np.abs(np.angle(np.exp(1j * (s_l * p_l - s_r * p_r - delta)))))
    return best


@functools.cache
def default_orbit_43():
    return jax.tree_util.tree_map(lambda v: v[0], DEFAULT(2, 1, jnp.array([43 * DEG]), 0.5, jnp.array([7.35 * DEG])))


@pytest.mark.parametrize("kind", ["rotational", "linear"])
def test_amplitude_of_rho_solves_the_cosine_conditions_and_the_phase_relation(kind):
    """At A = A(rho) some arccos branch satisfies the phase relation; at 1.01 A(rho) none does."""
    rho = np.linspace(0.05, 2.95, 59)
    rho = rho[np.abs(rho - np.round(rho)) > 0.02]  # away from the poles
    for theta_deg, e in [(43.0, 0.5), (30.0, 0.7), (60.0, 0.3)]:
        amp = np.asarray(AMPLITUDE(kind, 2, 1, jnp.asarray(rho), theta_deg * DEG, e))
        assert np.all(np.isfinite(amp) & (amp > 0))
        assert np.max(best_sign_combination(kind, rho, theta_deg * DEG, e, amp)) < 1e-7
        c_r, c_l, _ = arguments(kind, rho, theta_deg * DEG, e, amp)
        assert np.all(np.abs(c_r) <= 1 + 1e-12) and np.all(np.abs(c_l) <= 1 + 1e-12)
        off = best_sign_combination(kind, rho, theta_deg * DEG, e, 1.01 * amp)
        reachable = np.maximum(*map(np.abs, arguments(kind, rho, theta_deg * DEG, e, 1.01 * amp)[:2])) <= 1
        assert np.min(off[reachable]) > 1e-4


@pytest.mark.parametrize("kind", ["rotational"])  # the normal actuation: test_fold_... below
def test_orbits_on_the_amplitude_curve_are_fixed_points_found_by_newton_on_the_map(kind):
    """The closed form at (rho, A(rho)), with phases of both signs, is the fixed point Newton finds on the map."""
    theta, e = 41.0 * DEG, 0.6
    rho = np.array([0.4, 0.8, 1.15, 1.3, 1.6])
    amp = AMPLITUDE(kind, 2, 1, jnp.asarray(rho), theta, e)
    orbits = ORBIT[kind](2, 1, jnp.full(rho.shape, theta), jnp.full(rho.shape, e), amp, OMEGA, G, jnp.asarray(rho))
    assert np.all(np.asarray(orbits.exists))
    assert np.max(residuals(orbits)) < 1e-10
    phases = np.asarray(orbits.state.phase)
    assert (phases < 0).any() and (phases > 0).any()  # both signs of phi_r occur on the curve
    seeds = orbits.state._replace(vn=orbits.state.vn * (1 + 1e-4), phase=orbits.state.phase + 1e-4)
    found = FIND(orbits.params, seeds)
    assert np.all(np.asarray(found.exists))
    np.testing.assert_allclose(np.asarray(found.flight_times), np.asarray(orbits.flight_times), rtol=1e-9)


def test_every_root_of_all_period_two_is_an_orbit_and_none_is_missed():
    """Roots of A(rho) = A: each a fixed point of the map; their number equals a dense NumPy scan's."""
    theta, e = 43 * DEG, 0.5
    dense = np.linspace(1e-4, 3 - 1e-4, 300001)
    for amplitude in (7.35 * DEG, 8.0 * DEG, 10.5 * DEG):
        rho, ok = ALL("rotational", 2, 1, theta, e, amplitude, max_roots=8)
        rho = np.asarray(rho)[np.asarray(ok)]
        c_r, c_l, delta = arguments("rotational", dense, theta, e, 1.0)
        a_dense = np.sqrt(c_r**2 + c_l**2 - 2 * c_r * c_l * np.cos(delta)) / np.abs(np.sin(delta))
        f = a_dense - amplitude
        same_piece = np.floor(dense[:-1]) == np.floor(dense[1:])  # not across a pole (rho integer)
        crossings = np.sum(same_piece & ((f[:-1] < 0) != (f[1:] < 0)))
        assert rho.size == crossings and rho.size >= 2
        n = rho.size
        orbits = ORBIT["rotational"](2, 1, jnp.full(n, theta), jnp.full(n, e), jnp.full(n, amplitude), OMEGA, G,
                                     jnp.asarray(rho))
        assert np.all(np.asarray(orbits.exists))
        assert np.max(residuals(orbits)) < 1e-10


@pytest.mark.parametrize("kind", ["linear", "rotational"])
def test_fold_of_the_amplitude_curve_is_a_fold_of_the_orbit_equations(kind):
    """At the paper's branch's fold of A(rho) the orbit equations are singular (central differences).

    Normal actuation: the map is fixed by (theta, e, A), so its two-impact Jacobian has a multiplier
    +1 there (jacfwd and finite differences). Rotational wedge: the drive offsets of (64) follow the
    orbit (mu = 0 at its impacts), so the singular Jacobian is that of the residual with tied
    offsets (``orbit_residual(..., tie_offsets=True)``), and the map itself need not have a
    multiplier 1 at the fold.
    """
    theta, e = 43 * DEG, 0.5
    rho_f, amp_f = (float(v) for v in FOLD(kind, 2, 1, theta, e))
    turning = TURNING(kind, 2, 1, theta, e)
    assert np.any(np.isclose(np.asarray(turning.rho), rho_f, rtol=1e-10) & np.asarray(turning.minimum))
    orbit = jax.tree_util.tree_map(lambda v: v[0], ORBIT[kind](
        2, 1, jnp.array([theta]), jnp.array([e]), jnp.array([amp_f]), OMEGA, G, jnp.array([rho_f])))
    assert bool(orbit.exists) and residuals(jax.tree_util.tree_map(lambda v: v[None], orbit))[0] < 1e-10
    x0 = np.asarray(orbit.state.vector())
    tied = central_difference_jacobian(lambda x: TIED_RESIDUAL(jnp.asarray(x), orbit.params), x0)
    s = np.linalg.svd(tied, compute_uv=False)
    assert s[-1] < 1e-6 * s[0]
    # Away from the fold the equations are regular.
    far = jax.tree_util.tree_map(lambda v: v[0], ORBIT[kind](
        2, 1, jnp.array([theta]), jnp.array([e]), jnp.array([1.1 * amp_f]), OMEGA, G,
        jnp.asarray(ac.paper_branch_rho(kind, 2, 1, theta, e, 1.1 * amp_f)[0])[None]))
    s_far = np.linalg.svd(central_difference_jacobian(
        lambda x: TIED_RESIDUAL(jnp.asarray(x), far.params), np.asarray(far.state.vector())),
        compute_uv=False)
    assert s_far[-1] > 1e-3 * s_far[0]
    if kind == "linear":
        lam = np.asarray(STABILITY(orbit).multipliers)
        assert np.min(np.abs(lam - 1.0)) < 1e-6
        fd = central_difference_jacobian(lambda x: RETURN_MAP(jnp.asarray(x), orbit), x0)
        assert np.min(np.abs(np.linalg.eigvals(fd) - 1.0)) < 1e-5


def test_bracketed_newton_with_a_traced_direction_finds_the_root_of_either_slope():
    """One loop whose direction is data (turning points, every root) against the cube root, as the static solves.

    ``f = s (x^3 - 0.3)`` on [0, 1] increases for ``s = 1`` and decreases for ``s = -1``; both directions
    in one vmapped call, from a start whose first Newton step leaves the bracket (bisection).
    """
    root = 0.3 ** (1 / 3)

    def solve(sign, increasing):
        return ac._bracketed_newton(lambda x: sign * (x**3 - 0.3), 0.0, 1.0, 0.05, 40, increasing)

    signs = jnp.array([1.0, -1.0])
    traced = np.asarray(jax.jit(jax.vmap(lambda s: solve(s, s > 0)))(signs))
    static = [float(jax.jit(lambda: solve(1.0, True))()), float(jax.jit(lambda: solve(-1.0, False))())]
    np.testing.assert_allclose(traced, root, rtol=4 * np.finfo(float).eps)
    np.testing.assert_allclose(static, root, rtol=4 * np.finfo(float).eps)
    # The wrong direction keeps the wrong half of each bracket: it does not find the root.
    wrong = np.asarray(jax.jit(jax.vmap(lambda s: solve(s, s < 0)))(signs))
    assert np.all(np.abs(wrong - root) > 1e-3)


@pytest.mark.parametrize("kind, n, m", [("rotational", 2, 1), ("rotational", 3, 1), ("rotational", 5, 2),
                                        ("linear", 3, 1)])
def test_turning_points_are_the_extrema_of_a_dense_scan_and_no_others(kind, n, m):
    """Every turning point of A(rho) in the identity range, and no other, against a dense scan of A(rho).

    The scan evaluates (ii) through the steady state and the cosines (:func:`amplitude_of_rho`) on
    400 000 points per piece and takes the sign changes of its differences. For n = 2m + 1 the range
    ends at u = (2m - 1) rho = n, where A is finite (the curve crosses the period-one (n, m + 1)
    orbit): that end is not a fold (three false turning points were reported there before).
    """
    k = 2 * m - 1
    for theta in (30 * DEG, 43 * DEG, 60 * DEG):
        dense = []
        for j in range(max(0, k - 2), min(2 * n, k + 2)):
            u = np.linspace(j, j + 1, 400001)[1:-1]
            a = np.asarray(AMPLITUDE(kind, n, m, jnp.asarray(u / k), theta, 0.5))
            d = np.sign(np.diff(a))
            i = np.nonzero(d[:-1] != d[1:])[0]
            dense += [(u[i1 + 1] / k, a[i1 + 1], d[i1] < 0) for i1 in i]
        turning = TURNING(kind, n, m, theta, 0.5, max_points=8)
        ok = np.asarray(turning.valid)
        rho, amp, minimum = (np.asarray(v)[ok] for v in (turning.rho, turning.amplitude, turning.minimum))
        assert rho.size == len(dense) >= 2
        for (r, a, mn), r1, a1, mn1 in zip(dense, rho, amp, minimum):
            assert abs(r1 - r) < 1e-5 * n and abs(a1 - a) < 1e-9 * a and mn1 == mn
            near = np.asarray(AMPLITUDE(kind, n, m, jnp.asarray(r1 + np.array([-1e-4, 1e-4])), theta, 0.5))
            assert np.all(a1 < near) if mn1 else np.all(a1 > near)


def test_stable_orbit_below_the_old_arccos_edge_at_43_degrees():
    """Issue 11: theta = 43 deg, e = 0.5, A = 7.35 deg: a stable (2,1) orbit with phi_r < 0."""
    orbit = default_orbit_43()
    assert int(orbit.reason) == Reason.OK
    assert residuals(jax.tree_util.tree_map(lambda v: v[None], orbit))[0] < 1e-10
    rho = float(orbit.flight_times[0]) * OMEGA / np.pi  # (44) with 2m - 1 = 1
    assert rho == pytest.approx(1.193, abs=1e-3)
    assert float(orbit.state.phase) == pytest.approx(-0.039, abs=1e-3)
    assert float(orbit.params.phi_left) == pytest.approx(0.567, abs=1e-3)
    # The principal arccos of (53) would give phi_r > 0: this orbit is past phi_r = 0.
    c_r = arguments("rotational", rho, 43 * DEG, 0.5, 7.35 * DEG)[0]
    assert 1 - 1e-3 < c_r < 1
    jac = np.asarray(JACOBIAN(orbit))
    fd = central_difference_jacobian(lambda x: RETURN_MAP(jnp.asarray(x), orbit), np.asarray(orbit.state.vector()))
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6 * np.abs(jac).max())
    assert np.max(np.abs(np.linalg.eigvals(fd))) < 1
    assert STABILITY_LABELS[int(STABILITY(orbit).stability)] == "stable"


def old_rho(theta, e, amplitude, samples=512):
    """NumPy re-implementation of the old solve: principal arccos, 512 samples, bisection; NaN where none."""
    grid = np.linspace(0.0, 3.0, samples + 2)[1:-1]

    def mismatch(rho):
        c_r, c_l, delta = arguments("rotational", rho, theta, e, amplitude)
        ok = (np.abs(c_r) <= 1) & (np.abs(c_l) <= 1)
        h = np.angle(np.exp(1j * (np.arccos(np.clip(c_l, -1, 1)) - np.arccos(np.clip(c_r, -1, 1)) - delta)))
        return h, ok

    h, ok = mismatch(grid)
    change = ok[:-1] & ok[1:] & (np.sign(h[:-1]) != np.sign(h[1:])) & (np.abs(h[1:] - h[:-1]) < 1.0)
    if not change.any():
        return np.nan
    i = np.flatnonzero(change)[np.argmin(np.abs(0.5 * (grid[:-1] + grid[1:])[change] - 1.0))]
    lo, hi = grid[i], grid[i + 1]
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if np.sign(mismatch(mid)[0]) == np.sign(mismatch(lo)[0]):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_new_rho_equals_the_old_solve_on_the_principal_branch():
    thetas = np.array([40.5, 42.0, 43.0, 44.0, 46.0])
    amps = np.array([4.5, 7.45, 8.0, 9.0, 12.0])
    tt, aa = (v.ravel() for v in np.meshgrid(thetas * DEG, amps * DEG, indexing="ij"))
    for e in (0.5, 0.7):
        new = DEFAULT(2, 1, jnp.asarray(tt), e, jnp.asarray(aa))
        rho_new = np.asarray(new.flight_times[:, 0]) * OMEGA / np.pi
        compared = 0
        for i in range(tt.size):
            ref = old_rho(tt[i], e, aa[i])
            if not np.isfinite(ref):
                continue
            c_r, c_l, _ = arguments("rotational", ref, tt[i], e, aa[i])
            if max(abs(c_r), abs(c_l)) < 1:
                assert rho_new[i] == pytest.approx(ref, rel=1e-10)
                compared += 1
        assert compared >= 10


def test_rho_is_differentiable_by_the_implicit_function_theorem():
    rho_of, fold_amplitude = RHO, FOLD_AMPLITUDE
    a, h = 7.6 * DEG, 1e-6
    grad = float(jax.jit(jax.grad(rho_of))(a))
    fd = (float(rho_of(a + h)) - float(rho_of(a - h))) / (2 * h)
    assert grad == pytest.approx(fd, rel=1e-6)
    th = 43 * DEG
    grad = float(jax.jit(jax.grad(fold_amplitude))(th))
    fd = (float(fold_amplitude(th + h)) - float(fold_amplitude(th - h))) / (2 * h)
    assert grad == pytest.approx(fd, rel=1e-5)


def test_existence_edge_is_the_fold():
    """The default orbit exists exactly from A_fold up, for both models and several angles."""
    for theta_deg in (41.0, 43.0, 46.0):
        for e in (0.5, 0.7):
            _, amp_f = FOLD("rotational", 2, 1, theta_deg * DEG, e)
            amp = float(amp_f) * np.array([1 - 1e-9, 1 + 1e-9, 1.001, 1.1])
            o = DEFAULT(2, 1, jnp.full(4, theta_deg * DEG), e, jnp.asarray(amp))
            assert list(np.asarray(o.reason)) == [Reason.BELOW_MINIMUM_AMPLITUDE, 0, 0, 0]
            assert np.max(residuals(jax.tree_util.tree_map(lambda v: v[1:], o))) < 1e-9


def test_float32_gives_a_float32_accurate_orbit():
    with jax.enable_x64(False):
        rho32, found, _ = jax.jit(lambda t, a: ac.paper_branch_rho("rotational", 2, 1, t, 0.5, a))(
            np.float32(43 * DEG), np.float32(7.35 * DEG))
        assert rho32.dtype == jnp.float32 and bool(found)
    ref = float(jax.tree_util.tree_map(lambda v: v, default_orbit_43()).flight_times[0]) * OMEGA / np.pi
    assert abs(float(rho32) - ref) < 64 * np.finfo(np.float32).eps * ref
