"""Jacobians, multipliers and stability classes against independent results."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wedgejax import orbits as ob
from wedgejax.flight import fly
from wedgejax.models import BallState, ball_step, iterate, normal_step, rotational_step, step_reason
from wedgejax.multipliers import (
    Stability,
    analyse,
    characteristic_polynomial,
    jacobian,
    orbit_stability,
    polynomial_roots,
    return_map,
    schur_cohn,
)
from wedgejax.params import FixedEdges, NormalWedge, Sinusoid, State
from wedgejax.reasons import Reason

DEG = np.pi / 180
ALPHA_26 = np.sqrt(np.sqrt(5.0) - 2.0)  # (1 - a^2)/(1 + a^2)^2 = 1/2: theta ~ 25.9 deg


def assert_same_roots(actual, expected, atol):
    """Assert two multisets of complex numbers agree (greedy nearest matching)."""
    actual, expected = list(np.asarray(actual).ravel()), list(np.asarray(expected).ravel())
    assert len(actual) == len(expected)
    for z in expected:
        i = int(np.argmin([abs(z - w) for w in actual]))
        assert abs(actual[i] - z) <= atol, (actual, expected)
        actual.pop(i)


def orbit_cases():
    return {
        "fixed period one": ob.fixed_period_one(35 * DEG, 2.0),
        "elastic period two": ob.period_two_tau(35 * DEG, 1.2, 2.0),
        "linear period one": ob.linear_orbit(1, 1, 30 * DEG, 0.5, 0.6),
        "linear period two": ob.linear_orbit(2, 1, 43 * DEG, 0.5, 0.9),
        "square cartoon (3,1)": ob.square_orbit(3, 1, 0.7, 1.2),
        "rotational period one": ob.rotational_orbit(1, 1, 30 * DEG, 0.5, 7.5 * DEG),
        "rotational (3,2)": ob.rotational_orbit(3, 2, 40 * DEG, 0.7, 6 * DEG),
        "rotational period two": ob.rotational_orbit(2, 1, 43 * DEG, 0.5, 7.45 * DEG),
        "bouncing ball": ob.ball_orbit(1, 0.5, 0.3),
    }


@pytest.mark.parametrize("name", list(orbit_cases()))
def test_autodiff_jacobian_equals_central_differences(name, fd_jacobian):
    orbit = orbit_cases()[name]
    assert bool(orbit.exists)
    f = return_map(orbit)
    x0 = np.asarray(orbit.state.vector())[: jacobian(orbit).shape[0]]
    ad = np.asarray(jacobian(orbit))
    fd = fd_jacobian(lambda y: np.asarray(f(jnp.asarray(y))), x0, h=1e-6)
    np.testing.assert_allclose(ad, fd, rtol=1e-6, atol=1e-6 * np.max(np.abs(ad)))


def paper_13(alpha):
    a2 = alpha**2
    d = (1 + a2) ** 2
    return np.array([
        [(1 - 4 * a2 - a2**2) / d, 4 * a2 / d, -2 / (1 + a2)],
        [2 * (a2 - 1) / d, (a2 - 1) ** 2 / d, 2 / (1 + a2)],
        [2 * a2 * (1 - a2) / d, 4 * a2**2 / d, (1 - a2) / (1 + a2)],
    ])


@pytest.mark.parametrize("theta_deg", [10.0, 25.0, 40.0, 50.0, 70.0])
def test_period_one_jacobian_is_the_closed_form_13_with_eigenvalues_14(theta_deg):
    theta, g = theta_deg * DEG, 9.81
    orbit = ob.fixed_period_one(theta, 3.0, g)
    jac = np.asarray(jacobian(orbit))
    vn = float(orbit.state.vn)
    scale = np.diag([1.0, 1.0, g / vn])  # the paper's coordinates (dV_r, d|V_n|, g dR / |V_n*|)
    alpha = np.tan(theta)
    np.testing.assert_allclose(scale @ jac @ np.linalg.inv(scale), paper_13(alpha), atol=1e-12)
    a2 = alpha**2
    root = 2 * alpha * np.sqrt(complex((a2 - 1) * (a2 + 3)))
    eig14 = np.array([1.0, (1 - 4 * a2 - a2**2 + root) / (1 + a2) ** 2, (1 - 4 * a2 - a2**2 - root) / (1 + a2) ** 2])
    mult = np.asarray(orbit_stability(orbit).multipliers)
    assert_same_roots(mult, eig14, atol=1e-12)


def test_proposition_1():
    """Period-one orbit of the fixed elastic wedge: marginal below 45 deg, unstable at and above."""
    for theta_deg in [1.0, 10.0, 25.9, 30.0, 44.0, 44.99, 45.0, 45.01, 50.0, 80.0, 89.0]:
        orbit = ob.fixed_period_one(theta_deg * DEG, 1.0)
        orbit = orbit._replace(params=orbit.params._replace(law=FixedEdges()))
        cls = int(orbit_stability(orbit).stability)
        assert cls == (Stability.MARGINAL if theta_deg < 45 else Stability.UNSTABLE), theta_deg
    # The elastic-compensation law makes a dissipative wedge behave the same (Section III).
    for e in (0.0, 0.5):
        assert int(orbit_stability(ob.fixed_period_one(30 * DEG, 1.0, e=e)).stability) == Stability.MARGINAL
        assert int(orbit_stability(ob.fixed_period_one(60 * DEG, 1.0, e=e)).stability) == Stability.UNSTABLE


@jax.jit
def _period_two_classes_jit(theta, taus):
    return jax.vmap(lambda t: orbit_stability(ob.period_two_tau(theta, t, 1.0)).stability)(taus)


def _period_two_classes(theta_deg, taus):
    # One compiled program for every theta (an eager vmap would trace and dispatch per call).
    return np.asarray(_period_two_classes_jit(jnp.float64(theta_deg * DEG), jnp.asarray(taus)))


def test_proposition_2_and_fig_4():
    taus = np.linspace(0.05, 20.0, 800)
    for theta_deg in (50.0, 60.0, 75.0):
        cls = _period_two_classes(theta_deg, taus)
        assert np.all(np.isin(cls, [Stability.UNSTABLE, Stability.NONE]))
        assert np.any(cls == Stability.UNSTABLE)
    # Below 45 deg marginal and unstable orbits coexist, depending on tau_1 (the energy difference).
    for theta_deg in (15.0, 20.0, 30.0):
        cls = _period_two_classes(theta_deg, taus)
        assert np.any(cls == Stability.MARGINAL) and np.any(cls == Stability.UNSTABLE)
    for theta_deg in (5.0, 15.0, 30.0, 40.0, 44.0):
        cls = _period_two_classes(theta_deg, taus)
        assert np.any(cls == Stability.MARGINAL)
        assert not np.any(cls == Stability.STABLE)  # an elastic wedge is never exponentially stable


def test_every_period_two_orbit_is_unstable_near_26_degrees():
    theta = np.arctan(ALPHA_26)
    # The period-one eigenvalues (14) are exactly 1, +i, -i there...
    mult = np.asarray(orbit_stability(ob.fixed_period_one(theta, 1.0)).multipliers)
    assert_same_roots(mult, [1, 1j, -1j], atol=1e-12)
    # ...so the period-two orbits through tau_1 = 1 have a double -1 that splits onto the real axis.
    taus = np.concatenate([np.linspace(0.3, 0.999, 200), np.linspace(1.001, 3.0, 200)])
    f = jax.jit(jax.vmap(lambda t: orbit_stability(ob.period_two_tau(theta, t, 1.0))))
    res = f(jnp.asarray(taus))
    cls = np.asarray(res.stability)
    exists = cls != Stability.NONE
    assert exists.sum() > 100
    assert np.all(cls[exists] == Stability.UNSTABLE)
    assert np.all(np.asarray(res.spectral_radius)[exists] > 1.0)


def test_step_determinant_obeys_liouville():
    """det of one step = e |V_n| / |V_n^-|: the flight preserves the flux measure, the impact contracts by e.

    At a period-k orbit this gives det = e^k, whatever theta: the paper's (66) is not the determinant
    of the map it describes (it agrees only at e = 0 and e = 1).
    """
    rng = np.random.default_rng(0)
    theta, g, e = 35 * DEG, 9.81, 0.6
    rot = ob.rotational_orbit(1, 1, theta, e, 20 * DEG).params
    lin = NormalWedge(theta, e, g, Sinusoid(0.3, 2 * np.pi))
    for params, step in [(rot, rotational_step), (lin, normal_step)]:
        checked = 0
        while checked < 5:
            x = jnp.asarray([rng.normal(0, 1), rng.uniform(2, 6), rng.uniform(0.5, 3), rng.uniform(0, 6)])
            if int(step_reason(State.from_vector(x), params)) != Reason.OK:
                continue  # an inadmissible flight has no Jacobian to check
            checked += 1
            jac = jax.jacfwd(lambda y: step(State.from_vector(y), params)[0].vector())(x)
            vn_minus = fly(x[0], x[1], x[2], np.tan(theta), g).vn_minus
            assert float(jnp.linalg.det(jac)) == pytest.approx(float(e * x[1] / vn_minus), rel=1e-10)
    for theta_deg in (20.0, 45.0, 60.0):
        for e in (0.3, 0.7):
            alpha = np.tan(theta_deg * DEG)
            for n, m in [(1, 1), (3, 2)] + ([(2, 1), (4, 2)] if theta_deg == 45.0 else []):
                orbit = ob.rotational_orbit(n, m, theta_deg * DEG, e, 40 * DEG)
                assert bool(orbit.exists)
                det = float(np.linalg.det(np.asarray(jacobian(orbit))))
                assert det == pytest.approx(e**orbit.period, rel=1e-10)
            paper_66 = e * ((1 - e) * (3 * alpha**2 - 1) + 2 * (1 + alpha**2)) / ((1 + e) * (1 + alpha**2))
            assert abs(paper_66 - e) > 1e-3


def ball_band(n, e):
    """Holmes' band (43) for the ball itself: lower/upper bounds of A omega^2 / g."""
    k = n * np.pi * (1 - e) / (1 + e)
    return k, np.sqrt(k**2 + 1)


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("e", [0.2, 0.5, 0.8])
def test_bouncing_ball_band_43_from_the_jacobian(n, e):
    omega, g = 2 * np.pi, 9.81
    lo, hi = ball_band(n, e)
    to_a = g / omega**2
    for gamma, expected in [(lo * (1 - 1e-9), Stability.NONE), (lo * (1 + 1e-6), Stability.STABLE),
                            (0.5 * (lo + hi), Stability.STABLE), (hi * (1 - 1e-7), Stability.STABLE),
                            (hi * (1 + 1e-7), Stability.UNSTABLE)]:
        orbit = ob.ball_orbit(n, e, gamma * to_a, omega, g)
        assert int(orbit_stability(orbit).stability) == expected, (gamma, lo, hi)


@pytest.mark.parametrize("nm", [(1, 1), (2, 1), (3, 1), (3, 2), (4, 2)])
def test_square_cartoon_inherits_the_bouncing_ball(nm):
    """Fig. 5: each edge is a bouncing ball with gravity g sin(45 deg) and the normal amplitude A."""
    n, m = nm
    e, omega, g = 0.6, 2 * np.pi, 9.81
    g_edge = g / np.sqrt(2.0)
    lo, hi = ball_band(n, e)
    for gamma in (lo * 1.01, 0.5 * (lo + hi), hi * 1.05):
        amplitude = gamma * g_edge / omega**2  # i.e. sqrt(2) A omega^2 / g = gamma, as in (43)
        cartoon = ob.square_orbit(n, m, e, amplitude, omega, g)
        ball = ob.ball_orbit(n, e, amplitude, omega, g_edge)
        jac = np.asarray(jacobian(cartoon))
        if cartoon.period == 1:
            jac = jac @ jac  # one cartoon period of each edge's ball = two impacts
        p_cartoon = np.asarray(characteristic_polynomial(jnp.asarray(jac)))
        p_ball = np.asarray(characteristic_polynomial(jacobian(ball)))
        np.testing.assert_allclose(p_cartoon, np.polymul(p_ball, p_ball), rtol=1e-9, atol=1e-9)
        assert int(orbit_stability(cartoon).stability) == int(orbit_stability(ball).stability)


@jax.jit
def _rotational_classes(theta, e, amps):
    return jax.vmap(lambda a: orbit_stability(ob.rotational_orbit(1, 1, theta, e, a)).stability)(amps)


def _stable_width_deg(theta_deg, e=0.0):
    """Total width [deg] of the amplitudes where the rotational (1,1) orbit is stable, on a log grid."""
    a_min = float(ob.rotational_minimum_amplitude(1, theta_deg * DEG, e))
    amps = a_min * (1.0 + np.logspace(-9, 0.5, 6000))
    # One compiled program for every theta and e (a closure over them would compile per call).
    stable = np.asarray(_rotational_classes(jnp.float64(theta_deg * DEG), jnp.float64(e), amps)) == Stability.STABLE
    return float(np.sum(np.diff(amps)[stable[:-1]]) / DEG)


def test_fig_7a_e0_first_period_one_orbit_is_stabilisable_for_theta_15_to_40():
    """Paper: at e = 0 the (1,1) orbit is stabilisable for theta in about [15, 40] deg.

    The upper edge is sharp (between 39 and 40 deg). Below 15 deg the stable interval does not end:
    it narrows to a sliver just above the minimum amplitude (0.05 deg wide at 15 deg, 0.002 deg at
    8 deg), too thin for the paper's figure to show.
    """
    widths = {t: _stable_width_deg(t) for t in (8.0, 12.0, 15.0, 20.0, 30.0, 39.0, 40.0)}
    assert widths[39.0] > 0.1 and widths[40.0] == 0.0
    assert widths[15.0] > 0.04 and widths[30.0] > 1.0
    assert 0.0 < widths[8.0] < widths[12.0] < 0.02 < widths[15.0] < widths[20.0]


def test_fig_8b_square_21_orbit_needs_e_above_about_0_7():
    amps = np.linspace(0.1, 80.0, 4000) * DEG
    f = jax.jit(jax.vmap(lambda e, a: orbit_stability(ob.square_orbit(2, 1, e, a, model="rotational")).stability,
                         (None, 0)))
    for e in (0.3, 0.5, 0.6, 0.65):
        assert not np.any(np.asarray(f(e, amps)) == Stability.STABLE), e
    for e in (0.75, 0.85):
        assert np.any(np.asarray(f(e, amps)) == Stability.STABLE), e


def test_roots_and_jury_against_numpy():
    rng = np.random.default_rng(1)
    for d in (2, 3, 4):
        mats = rng.normal(0, 0.6, (300, d, d))
        polys = np.asarray(jax.jit(jax.vmap(characteristic_polynomial))(jnp.asarray(mats)))
        roots = np.asarray(jax.jit(jax.vmap(polynomial_roots))(jnp.asarray(polys)))
        jury = np.asarray(jax.jit(jax.vmap(schur_cohn))(jnp.asarray(polys)))
        for mat, poly, root, refl in zip(mats, polys, roots, jury):
            np.testing.assert_allclose(poly, np.poly(mat), atol=1e-12)
            eig = np.linalg.eigvals(mat)
            assert_same_roots(root, eig, atol=1e-7)
            radius = np.max(np.abs(eig))
            if abs(radius - 1.0) > 1e-9:
                assert bool(np.all(np.abs(refl) < 1)) == (radius < 1.0)


def test_schur_cohn_on_polynomials_with_known_roots():
    cases = [([0.5, -0.5, 0.2 + 0.3j, 0.2 - 0.3j], True), ([0.99, 0.1, -0.3, 0.0], True),
             ([1.01, 0.1, -0.3, 0.2], False), ([0.3, 0.3, 0.9j, -0.9j], True), ([0.3, 0.3, 1.1j, -1.1j], False)]
    for roots, inside in cases:
        poly = np.real(np.poly(roots))
        assert bool(np.all(np.abs(np.asarray(schur_cohn(jnp.asarray(poly)))) < 1)) == inside


def test_nonexistent_orbit_is_never_stable():
    stable_matrix = 0.1 * jnp.eye(4)
    res = analyse(stable_matrix, jnp.asarray(False), jnp.asarray(False), jnp.asarray(False))
    assert int(res.stability) == Stability.NONE and np.isnan(float(res.spectral_radius))
    nan_matrix = jnp.full((4, 4), jnp.nan)
    res = jax.vmap(analyse, (0, 0, None, None))(jnp.stack([nan_matrix, stable_matrix]), jnp.asarray([False, True]),
                                                jnp.asarray(False), jnp.asarray(False))
    assert list(np.asarray(res.stability)) == [Stability.NONE, Stability.STABLE]
    below = ob.rotational_orbit(1, 1, 30 * DEG, 0.5, 1 * DEG)
    assert int(orbit_stability(below).stability) == Stability.NONE


def test_iterate_composes_steps():
    orbit = ob.rotational_orbit(2, 1, 43 * DEG, 0.5, 7.45 * DEG)
    s1, t1 = rotational_step(orbit.state, orbit.params, 0)
    s2, t2 = rotational_step(s1, orbit.params, 1)
    s, t = iterate(orbit.state, orbit.params, 2)  # one compiled program: equal to rounding, not bit for bit
    np.testing.assert_allclose(np.asarray(s.vector()), np.asarray(s2.vector()), rtol=1e-13)
    np.testing.assert_allclose(np.asarray(t), [float(t1), float(t2)], rtol=1e-13)
    s, t = iterate.uncompiled(orbit.state, orbit.params, 2)  # operation by operation, as the steps above
    np.testing.assert_array_equal(np.asarray(s.vector()), np.asarray(s2.vector()))
    np.testing.assert_array_equal(np.asarray(t), [float(t1), float(t2)])
    b = ob.ball_orbit(2, 0.5, 0.4)
    nb, _ = ball_step(b.state, b.params)
    np.testing.assert_allclose(np.asarray(nb.vector())[0], float(b.state.v), rtol=1e-12)
    assert isinstance(nb, BallState)


def test_elastic_driven_maps_are_reciprocal_and_never_exponentially_stable():
    """At e = 1 the driven maps conserve phase volume with a reciprocal spectrum (Appendix II's remark).

    The class is decided from the polynomial's structure; check it against numpy's eigenvalues.
    """
    th, amp = np.meshgrid(np.array([20.0, 30.0, 40.0, 45.0]) * DEG, np.linspace(2.0, 40.0, 20) * DEG)
    th, amp = jnp.asarray(th.ravel()), jnp.asarray(amp.ravel())
    families = {
        "rotational": lambda t, a: ob.rotational_orbit(1, 1, t, 1.0, a),
        "linear": lambda t, a: ob.linear_orbit(1, 1, t, 1.0, 3.0 * a),
        "ball": lambda t, a: ob.ball_orbit(1, 1.0, a),
    }
    seen = set()
    for make in families.values():
        def one(t, a, make=make):
            orbit = make(t, a)
            return orbit.exists, orbit_stability(orbit), jacobian(orbit)

        exists, res, jac = jax.jit(jax.vmap(one))(th, amp)
        for k in np.flatnonzero(np.asarray(exists)):
            poly = np.asarray(res.polynomial[k])
            np.testing.assert_allclose(poly, poly[::-1], atol=1e-10 * np.max(np.abs(poly)))
            eig = np.linalg.eigvals(np.asarray(jac[k]))
            on_circle = np.all(np.abs(np.abs(eig) - 1.0) < 1e-6)
            cls = int(res.stability[k])
            assert cls == (Stability.MARGINAL if on_circle else Stability.UNSTABLE)
            seen.add(cls)
    assert seen == {Stability.MARGINAL, Stability.UNSTABLE}
