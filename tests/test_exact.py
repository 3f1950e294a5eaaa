"""Tests of the exact rotational wedge (wedgejax.exact), against independent references.

References: the plain-NumPy event-driven simulator tests/numpy_exact_sim.py (global frame, both
edges moving, its own root finder and Cartesian impact law); central finite differences; the
closed forms (55), (57), (58) of the paper typed out here; the Liouville (flux) argument for the
determinant, derived in docs/exact.md; the paper's printed (66).
"""

import functools
import io
import json
import math
import sys
from contextlib import redirect_stdout
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import wedgejax as wj
from wedgejax import exact as ex
from wedgejax.multipliers import Stability
from wedgejax.params import State
from wedgejax.reasons import Reason

sys.path.insert(0, str(Path(__file__).parent))
import numpy_exact_sim as sim  # noqa: E402

TWO_PI = 2.0 * math.pi
G = 9.81
DEG = math.pi / 180.0

# Compiled once for the whole file: the exact step is costly to compile, cheap to run.
step = ex.exact_step_parts  # jitted in the package


@jax.jit
def jac_two(x, params):
    return jax.jacfwd(lambda y: ex.iterate_exact(State.from_vector(y), params, 2)[0].vector())(x)


from_seed = jax.jit(ex.exact_orbit_from_seed)  # Newton with tied offsets, from any seed
small_orbit = jax.jit(wj.rotational_orbit, static_argnums=(0, 1))  # the seeds (rho solved by bisection)
small_jacobian = jax.jit(lambda theta, e, a: wj.jacobian(wj.rotational_orbit(1, 1, theta, e, a)))


def closed_form(m, theta, e, amplitude, omega=TWO_PI, g=G):
    """The paper's period-one orbit (55)-(58), written out independently of the package."""
    a2 = math.tan(theta) ** 2
    vn = (1 + a2) / a2 * (2 * m - 1) * math.pi * g / (2 * omega)  # (55)
    r = (1 + a2) / (4 * a2) * ((2 * m - 1) * math.pi / omega) ** 2 * g  # (57)
    phi = math.acos((1 - e) / (1 + e) * 2 * math.sqrt(a2) / (amplitude * (2 * m - 1) * math.pi))  # (58)
    return np.array([0.0, vn, r, phi]), (2 * m - 1) * math.pi / omega


def exact_params(theta, e, amplitude, phi_right, phi_left, omega=TWO_PI, g=G):
    return ex.ExactWedge(*(jnp.asarray(float(v)) for v in (theta, e, amplitude, omega, g, phi_right, phi_left)))


def wiper(p: ex.ExactWedge) -> sim.Wiper:
    # The package's left offset is in the mirrored phase (half a period later): global = mirrored - pi.
    return sim.Wiper(float(p.theta), float(p.e), float(p.amplitude), float(p.omega), float(p.g),
                     float(p.phi_right), float(p.phi_left) - math.pi)


def simulate_states(p, x0, impacts, dt=2e-4):
    w = wiper(p)
    t0, x, y, vx, vy = sim.from_state(w, *x0)
    imps = sim.simulate(w, t0, x, y, vx, vy, "R", impacts, dt=dt)
    return t0, imps, [sim.to_state(w, i) for i in imps]


def wrapped(a):
    return (np.asarray(a) + math.pi) % TWO_PI - math.pi


# ----------------------------------------------------------------------------------------
# The map against the independent simulator.
# ----------------------------------------------------------------------------------------

CASES = {
    # (n, m, theta, e, A): perturbations of an orbit, so the edges are off theta at the impacts.
    "(1,1) 30 deg": (1, 1, 30 * DEG, 0.7, 4.5 * DEG, [0.3, 0.4, -0.1, 0.15]),
    "(1,1) 40 deg, large A": (1, 1, 40 * DEG, 0.5, 14 * DEG, [-0.2, 0.3, 0.05, -0.1]),
    "(2,1) 43 deg (Fig. 11)": (2, 1, 43 * DEG, 0.5, 7.45 * DEG, [0.05, -0.08, 0.02, 0.02]),
}


@pytest.mark.parametrize("case", CASES)
def test_map_agrees_with_numpy_simulator_over_twelve_impacts(case):
    n, m, theta, e, amplitude, kick = CASES[case]
    seed = small_orbit(n, m, theta, e, amplitude)
    p = exact_params(theta, e, amplitude, seed.params.phi_right, seed.params.phi_left)
    x0 = np.asarray(seed.state.vector()) + np.array(kick)
    t0, imps, ref = simulate_states(p, x0, 12)

    state, t, mus = State.from_vector(jnp.asarray(x0)), t0, []
    for k, (imp, want) in enumerate(zip(imps, ref)):
        out = step(state, p, jnp.int32(k % 2))
        assert int(out.reason) == Reason.OK
        state, t = out.state, t + float(out.time)
        got = np.asarray(state.vector())
        # The simulator searched both edges: the impacts alternate, as the map assumes.
        assert imp.side == ("L" if k % 2 == 0 else "R")
        assert abs(t - imp.time) < 1e-9
        np.testing.assert_allclose(got[:3], want[:3], rtol=0, atol=1e-9 * max(1.0, np.abs(want[:3]).max()))
        assert abs(wrapped(got[3] - want[3])) < 1e-9
        mus.append(float(out.mu))
    # Not a trivial check: the edges were well away from theta at the impacts.
    assert max(abs(u) for u in mus) > 0.05 * amplitude


def test_map_stops_where_the_simulator_finds_the_ball_back_on_the_same_edge():
    # A larger kick of the 40 deg case: after five alternating impacts the ball falls back on the
    # edge it has just left. The simulator searches both edges and finds it; the map must say so.
    theta, e, amplitude = 40 * DEG, 0.5, 14 * DEG
    seed = small_orbit(1, 1, theta, e, amplitude)
    p = exact_params(theta, e, amplitude, seed.params.phi_right, seed.params.phi_left)
    x0 = np.asarray(seed.state.vector()) + np.array([-0.4, 0.6, 0.1, -0.2])
    _, imps, _ = simulate_states(p, x0, 8)
    sides = [i.side for i in imps]
    first_repeat = next(k for k in range(1, len(sides)) if sides[k] == sides[k - 1])
    state = State.from_vector(jnp.asarray(x0))
    for k in range(first_repeat + 1):
        out = step(state, p, jnp.int32(k % 2))
        want = Reason.SAME_EDGE_FIRST if k == first_repeat else Reason.OK
        assert int(out.reason) == want, (k, sides)
        state = out.state


def test_jacobian_matches_finite_differences_of_the_simulator(fd_jacobian):
    theta, e, amplitude = 30 * DEG, 0.7, 6 * DEG
    seed = small_orbit(1, 1, theta, e, amplitude)
    p = exact_params(theta, e, amplitude, seed.params.phi_right, seed.params.phi_left)
    x0 = np.asarray(seed.state.vector()) + np.array([0.1, -0.2, 0.05, 0.1])

    def two_impacts(x):
        return simulate_states(p, x, 2, dt=1e-3)[2][-1]

    fd = fd_jacobian(two_impacts, x0)
    ad = np.asarray(jac_two(jnp.asarray(x0), p))
    np.testing.assert_allclose(ad, fd, rtol=0, atol=2e-6 * np.abs(fd).max())


# ----------------------------------------------------------------------------------------
# First crossing, the edge just left, grazes: reported, never guessed.
# ----------------------------------------------------------------------------------------


def test_first_crossing_is_taken_when_it_comes_before_the_steady_impact():
    # A seed whose phase puts the receding left edge inside the fixed line just before the steady
    # time (cos(phi) < 0 there, and the edge recedes faster than the ball approaches).
    theta, e, amplitude = 20 * DEG, 0.7, 15 * DEG
    orbit = small_orbit(1, 1, theta, e, amplitude)
    phi = math.pi + 0.25
    seed = orbit.state._replace(phase=jnp.asarray(phi))
    p = exact_params(theta, e, amplitude, phi, phi)
    assert bool(ex.edges_in_range(p))
    out = step(seed, p, jnp.int32(0))
    t0, imps, _ = simulate_states(p, np.asarray(seed.vector()), 1, dt=1e-4)
    assert imps[0].side == "L"
    assert abs(float(out.time) - (imps[0].time - t0)) < 1e-9
    assert float(out.time) < 0.9 * float(orbit.flight_times[0])  # well before the fixed-wedge arrival
    flagged = from_seed(p, seed, orbit.flight_times)
    assert int(flagged.reason) == ex.EARLIER_CROSSING
    assert np.all(np.isnan(np.asarray(flagged.state.vector())))


def _leaving_state(theta, amplitude, phase, r, w0):
    """A state on the right edge (mu = 0) leaving it at relative normal speed w0, the edge pushing."""
    mu_dot = amplitude * TWO_PI * math.cos(phase)
    vn = (w0 + r * math.cos(theta) * mu_dot) / math.sin(theta)
    return State(jnp.asarray(0.0), jnp.asarray(vn), jnp.asarray(r), jnp.asarray(phase))


def test_return_onto_the_edge_just_left_is_reported_and_a_graze_is_not_guessed():
    # The edge accelerates towards a ball that leaves it slowly: it catches the ball again.
    theta, amplitude, phase, r = 30 * DEG, 8 * DEG, -math.pi / 4, 2.0
    p = exact_params(theta, 0.7, amplitude, phase, 0.3)
    w = wiper(p)

    def first_side(w0):
        s = _leaving_state(theta, amplitude, phase, r, w0)
        t0, x, y, vx, vy = sim.from_state(w, *np.asarray(s.vector()))
        return sim.next_impact(w, t0, x, y, vx, vy, "R", dt=1e-5, horizon=1.5)[1]

    def code(w0):
        return int(step(_leaving_state(theta, amplitude, phase, r, w0), p, jnp.int32(0)).reason)

    assert first_side(0.05) == "R" and code(0.05) == Reason.SAME_EDGE_FIRST
    assert first_side(2.0) == "L" and code(2.0) == Reason.OK
    masked, time = ex.exact_step(_leaving_state(theta, amplitude, phase, r, 0.05), p, 0)
    assert np.isnan(float(time)) and np.all(np.isnan(np.asarray(masked.vector())))
    # Between the two, the return becomes a tangency: bisect onto it. There the step must say
    # "grazing" (or "same edge"), never return a guessed impact on the other edge.
    lo, hi = 0.05, 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if code(mid) == Reason.SAME_EDGE_FIRST else (lo, mid)
    at = step(_leaving_state(theta, amplitude, phase, r, hi), p, jnp.int32(0))
    if int(at.reason) != ex.GRAZING:  # a pass certified at rounding distance: then it must be right
        assert int(at.reason) == Reason.OK and first_side(hi) == "L"
    assert first_side(hi * (1 + 1e-3)) == "L" and code(hi * (1 + 1e-3)) == Reason.OK


def test_certified_march_takes_the_first_root_and_stops_at_a_double_one():
    # The march on functions with known roots; |h''| = 2 <= the bound g = 9.81 of a still flight.
    f = ex._Flight(*(jnp.asarray(v) for v in (1.0, 1.0, 0.0, 0.0, 0.0, 0.5, 0.0, TWO_PI, G, 0.0, 0.0)))

    def run(c):
        h = lambda t, _: (t - 1.0) ** 2 - c  # noqa: E731
        dh = lambda t, _: 2.0 * (t - 1.0)  # noqa: E731
        return ex._march(h, dh, f, jnp.asarray(0.0), jnp.asarray(3.0), ex.MARCH_STEPS)

    t, end, root, steps = run(1e-4)  # roots at 0.99 and 1.01: the first, never the second
    assert bool(root) and not bool(end) and abs(float(t) - 0.99) < 1e-12
    t, end, root, steps_graze = run(0.0)  # a double root (a graze): approached, never stepped over,
    assert not bool(end) and abs(float(t) - 1.0) < 1e-6  # and only linearly (the search then sees
    assert steps_graze > 2 * steps  # the zero slope there and reports GRAZING)
    t, end, root, _ = run(-0.5)  # clear of the axis: reaches the end
    assert bool(end) and not bool(root)


def test_inadmissible_flights_have_codes_not_numbers():
    theta, amplitude, phase, r = 30 * DEG, 8 * DEG, 0.4, 2.0
    p = exact_params(theta, 0.7, amplitude, phase, phase)
    approaching = _leaving_state(theta, amplitude, phase, r, -0.5)  # moving into the edge
    assert int(step(approaching, p, jnp.int32(0)).reason) == Reason.NOT_LEAVING
    nan = approaching._replace(vr=jnp.asarray(jnp.nan))
    assert int(step(nan, p, jnp.int32(0)).reason) == Reason.NOT_FINITE
    # e = 0 (no relative normal speed after the impact): see test_plastic_impact_....


# ----------------------------------------------------------------------------------------
# Periodic orbits: Newton on the exact map lands on the closed forms.
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("m, theta_deg, e, amp_deg", [(1, 30, 0.7, 4.5), (1, 20, 0.5, 4.6), (2, 35, 0.6, 3.0)])
def test_newton_from_perturbed_seeds_finds_the_closed_form(m, theta_deg, e, amp_deg):
    theta, amplitude = theta_deg * DEG, amp_deg * DEG
    want, dt = closed_form(m, theta, e, amplitude)
    p = exact_params(theta, e, amplitude, 0.0, 0.0)  # offsets follow the candidate (tied)
    for kick in ([0.3, 0.2, -0.05, 0.03], [-0.2, -0.3, 0.08, -0.04]):
        seed = State.from_vector(jnp.asarray(want * np.array([1, 1.03, 0.98, 1]) + np.array(kick)))
        # No small-amplitude flight times to compare with (zeros): Newton from a seed off the orbit.
        orbit = from_seed(p, seed, jnp.zeros(1))
        assert int(orbit.reason) == Reason.OK
        got = np.asarray(orbit.state.vector())
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
        assert abs(float(orbit.flight_times[0]) - dt) < 1e-9
        # mu = 0 at the impact: the offsets are the impact phase, as (64) asks.
        assert abs(float(orbit.params.phi_right) - want[3]) < 1e-9


def test_exact_orbit_analysis_multipliers_match_the_simulators_jacobian(fd_jacobian):
    theta, e, amplitude = 30 * DEG, 0.7, 4.5 * DEG
    cls, rho, reason, mult = ex.classify("exact", 1, 1, theta, e, amplitude)
    _, small_rho, _, _ = ex.classify("rotational", 1, 1, theta, e, amplitude)
    want, _ = closed_form(1, theta, e, amplitude)
    p = exact_params(theta, e, amplitude, want[3], want[3])

    def one_impact(x):
        return simulate_states(p, x, 1, dt=1e-3)[2][-1]

    jac = fd_jacobian(one_impact, want)
    z = np.linalg.eigvals(jac)
    assert int(reason) == Reason.OK and int(cls) == Stability.STABLE
    np.testing.assert_allclose(np.sort_complex(np.asarray(mult)), np.sort_complex(z), atol=1e-6)
    assert abs(float(rho) - np.abs(z).max()) < 1e-6
    # The exact model's multipliers are not the small-amplitude model's (the point of the model).
    assert abs(float(rho) - float(small_rho)) > 0.05


def test_determinant_is_e_squared_per_impact_not_e_nor_the_papers_66(fd_jacobian):
    # Liouville: the flight preserves |w| ds dt dvx dvy with w the normal velocity relative to the
    # surface crossed, and restitution scales velocities by det = e; so det P(x) = e w+(x) / w-(P x).
    # On an orbit w+ = e w- at every impact: det = e^(2k). The small-amplitude flight is that of the
    # fixed wedge (w relative to the fixed edge, which the kick restores): det = e^k on its orbits.
    thetas, es, amps = np.array([20, 30, 40]) * DEG, np.array([0.5, 0.7, 0.9]), np.array([4.5, 4.5, 3.0]) * DEG
    _, _, reason_x, mult_x = ex.classify("exact", 1, 1, thetas, es, amps)
    _, _, reason_s, mult_s = ex.classify("rotational", 1, 1, thetas, es, amps)
    assert np.all(reason_x == Reason.OK) and np.all(reason_s == Reason.OK)
    for j, (theta, e) in enumerate(zip(thetas, es)):
        d_exact, d_small = np.prod(mult_x[j]).real, np.prod(mult_s[j]).real  # det = product of multipliers
        assert abs(d_exact - e**2) < 1e-9 and abs(d_small - e) < 1e-9
        a2 = math.tan(theta) ** 2
        d_66 = e * ((1 - e) * (3 * a2 - 1) + 2 * (1 + a2)) / ((1 + e) * (1 + a2))
        assert abs(d_66 - d_exact) > 0.05 and abs(d_66 - d_small) > 0.05
    # Period two: e^4 (exact) and e^2 (small amplitude) for the (2,1) orbit of Fig. 11.
    theta, e, amplitude = 43 * DEG, 0.5, 7.45 * DEG
    seed = small_orbit(2, 1, theta, e, amplitude)
    p = exact_params(theta, e, amplitude, seed.params.phi_right, seed.params.phi_left)
    x = seed.state.vector()
    back = ex.iterate_exact(seed.state, p, 2)[0].vector()  # the small-amplitude orbit is exact too
    np.testing.assert_allclose(np.asarray(back[:3]), np.asarray(x[:3]), rtol=1e-11)
    assert abs(float(np.linalg.det(np.asarray(jac_two(x, p)))) - e**4) < 1e-9
    assert abs(float(np.linalg.det(np.asarray(jax.jit(wj.jacobian)(seed)))) - e**2) < 1e-9
    # Off the orbit, the flux formula itself, with w from the simulator's Cartesian velocities.
    theta, e, amplitude = 30 * DEG, 0.7, 6 * DEG
    seed = small_orbit(1, 1, theta, e, amplitude)
    p = exact_params(theta, e, amplitude, seed.params.phi_right, seed.params.phi_left)
    x0 = np.asarray(seed.state.vector()) + np.array([0.1, -0.2, 0.05, 0.1])
    w = wiper(p)

    def relative_normal(t, side, x, y, vx, vy):
        dx, dy = w.direction(side, t)
        nx, ny = (-dy, dx) if side == "R" else (dy, -dx)
        om = w.rotation_rate(t)
        return (vx + om * y) * nx + (vy - om * x) * ny

    t0, x, y, vx, vy = sim.from_state(w, *x0)
    imp = sim.simulate(w, t0, x, y, vx, vy, "R", 1)[0]
    tau = imp.time - t0
    w_plus = relative_normal(t0, "R", x, y, vx, vy)
    w_minus = -relative_normal(imp.time, "L", imp.x, imp.y, vx, vy - G * tau)
    jac = fd_jacobian(lambda z: simulate_states(p, z, 1, dt=1e-3)[2][-1], x0)
    assert abs(np.linalg.det(jac) - e * w_plus / w_minus) < 1e-6


def two_impact_jacobians(theta, e, amplitude):
    """Return the two-impact Jacobians (exact, small amplitude) at the (1, 1) orbit (55)-(58)."""
    want, _ = closed_form(1, theta, e, amplitude)
    jx = np.asarray(jac_two(jnp.asarray(want), exact_params(theta, e, amplitude, want[3], want[3])))
    js = np.asarray(small_jacobian(theta, e, amplitude))
    return jx, js @ js


def test_models_converge_as_e_tends_to_one():
    # The models differ through the edges' motion near the impacts; at the steady impact the edge
    # turns at A omega cos(phi*) = omega (1 - e)/(1 + e) 2 alpha / pi by (58), whatever A. At e = 1 the
    # Jacobians coincide; the difference is first order in (1 - e).
    theta = 30 * DEG
    gaps = []
    for one_minus_e in (0.02, 0.01, 0.005):
        e = 1 - one_minus_e
        amplitude = 2 * float(wj.orbits.rotational_minimum_amplitude(1, theta, e))
        jx, js = two_impact_jacobians(theta, e, amplitude)
        gaps.append(np.abs(jx - js).max() / np.abs(js).max())
    slopes = np.diff(np.log(gaps)) / np.diff(np.log([0.02, 0.01, 0.005]))
    assert np.all((slopes > 0.85) & (slopes < 1.15)), slopes
    jx, js = two_impact_jacobians(theta, 1.0, 4 * DEG)
    np.testing.assert_allclose(jx, js, atol=1e-12 * np.abs(js).max())


def test_phase_derivative_through_newton_is_the_closed_forms():
    # d phi*/dA through Newton (custom_root) and the impact-time IFT (custom_jvp), against (58).
    theta, e, amplitude = 30 * DEG, 0.7, 4.5 * DEG
    want, dt = closed_form(1, theta, e, amplitude)
    p = exact_params(theta, e, amplitude, want[3], want[3])
    seed = State.from_vector(jnp.asarray(want))

    def phase(a):
        return ex.exact_orbit_from_seed(p._replace(amplitude=a), seed, jnp.full(1, dt)).state.phase

    dphi = jax.jit(jax.grad(phase))(jnp.asarray(amplitude))
    c = (1 - e) / (1 + e) * 2 * math.tan(theta) / math.pi
    want = c / (amplitude**2 * math.sqrt(1 - (c / amplitude) ** 2))
    assert abs(float(dphi) - want) < 1e-8 * want


# ----------------------------------------------------------------------------------------
# Sweeps: vmapped, nothing raises, inadmissible points flagged and never stable.
# ----------------------------------------------------------------------------------------


def test_vmapped_sweep_flags_inadmissible_points():
    thetas = np.array([30, 80, 6, 30, 40, 20, 60]) * DEG
    es = np.array([0.7, 0.7, 0.9, 0.7, 0.5, 0.9, 0.8])
    amps = np.array([4.5, 12.0, 8.0, 1.0, 12.0, 1.0, 20.0]) * DEG
    cls, rho, reason, _ = ex.classify("exact", 1, 1, thetas, es, amps)
    small_cls, _, small_reason, _ = ex.classify("rotational", 1, 1, thetas, es, amps)
    for j in range(thetas.size):
        th, e, a = thetas[j], es[j], amps[j]
        c = (1 - e) / (1 + e) * 2 * math.tan(th) / a / math.pi  # arccos argument of (58)
        if c > 1:
            assert reason[j] == Reason.BELOW_MINIMUM_AMPLITUDE == small_reason[j]
        else:
            # Each edge sweeps theta + A sin(phi*) -/+ A; both must stay inside (0, 90) degrees.
            s = math.sqrt(1 - c * c)
            inside = th + a * s - a > 0 and th + a * s + a < math.pi / 2
            assert small_reason[j] == Reason.OK
            assert (reason[j] == Reason.OK) == inside, j
            if not inside:
                assert reason[j] == ex.EDGE_OUT_OF_RANGE
        if reason[j] != Reason.OK:
            assert cls[j] == Stability.NONE and np.isnan(rho[j])
    assert reason[0] == Reason.OK and cls[0] == Stability.STABLE
    assert {int(r) for r in reason} >= {Reason.OK, ex.EDGE_OUT_OF_RANGE, Reason.BELOW_MINIMUM_AMPLITUDE}


def test_sweep_of_the_exact_model_equals_its_point_analyses(tmp_path):
    """`--model exact` through the sweep engine: same classes and radii as the point analyses."""
    from wedgejax.sweep import load_atlas, save_atlas, sweep

    thetas = np.array([20.0, 30.0, 80.0]) * DEG
    amps = np.array([1.0, 4.5, 8.0, 12.0]) * DEG
    atlas = sweep("exact", 1, 1, thetas, 0.7, amps, chunk_size=64, progress=False)
    th, aa = np.meshgrid(thetas, amps, indexing="ij")
    cls, rho, reason, _ = ex.classify("exact", 1, 1, th.ravel(), np.full(th.size, 0.7), aa.ravel())
    np.testing.assert_array_equal(np.asarray(atlas.stability)[:, 0, :].ravel(), np.asarray(cls))
    np.testing.assert_array_equal(np.asarray(atlas.reason)[:, 0, :].ravel(), np.asarray(reason))
    np.testing.assert_allclose(np.asarray(atlas.spectral_radius)[:, 0, :].ravel(), np.asarray(rho), rtol=1e-12)
    assert not np.any(np.asarray(atlas.stable) & ~np.asarray(atlas.exists))
    path = tmp_path / "exact.npz"
    save_atlas(path, atlas)
    np.testing.assert_array_equal(np.asarray(load_atlas(path).stability), np.asarray(atlas.stability))


def test_stable_intervals_shift_up_and_converge_to_the_small_angle_ones_at_high_e():
    thetas = np.full(3, 30 * DEG)
    es = np.array([0.5, 0.9, 0.98])
    small = ex.stable_amplitude_intervals("rotational", 1, 1, thetas, es, samples=64)
    exact = ex.stable_amplitude_intervals("exact", 1, 1, thetas, es, samples=64)
    lo_gap, hi_gap = [], []
    for s, x, e in zip(small, exact, es):
        assert len(s) == len(x) == 1
        (s,), (x,) = s, x
        a_min = float(wj.orbits.rotational_minimum_amplitude(1, 30 * DEG, e))
        # The interval opens just above the minimum amplitude (58) with a branch point and closes with a
        # Neimark-Sacker pair, in both models.
        assert a_min < s.lo < 1.1 * a_min and a_min < x.lo < 1.1 * a_min
        assert (s.lo_kind, s.hi_kind, x.lo_kind, x.hi_kind) == ("branch-point", "neimark-sacker") * 2
        # The multipliers at the ends sit on the unit circle (independent of the bisection).
        for model, a in (("rotational", s.hi), ("exact", x.hi), ("exact", x.lo)):
            _, rho, _, _ = ex.classify(model, 1, 1, 30 * DEG, e, a)
            assert abs(float(rho) - 1.0) < 1e-6
        lo_gap.append(x.lo / s.lo - 1)
        hi_gap.append(x.hi / s.hi - 1)
    # Exact intervals lie higher; the gap shrinks as e -> 1, about as (1 - e)^2.
    assert all(g > 0 for g in lo_gap + hi_gap)
    for gap in (lo_gap, hi_gap):
        rate = math.log(gap[1] / gap[2]) / math.log(0.1 / 0.02)
        assert 1.6 < rate < 2.4, rate


# ----------------------------------------------------------------------------------------
# The command line and the figure.
# ----------------------------------------------------------------------------------------


def test_cli_orbit_model_exact():
    from wedgejax.cli import main

    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["orbit", "--model", "exact", "--theta", "30", "--e", "0.7", "--amplitude", "4.5", "--json"]) == 0
    report = json.loads(buf.getvalue())
    # The keys of the rotational model's report (cli.orbit_report), but the minimum amplitude.
    assert {"exists", "reason", "stability", "spectral_radius", "multipliers", "state", "flight_times",
            "parameters", "period"} <= set(report)
    assert report["exists"] and report["stability"] == "stable" and report["period"] == 1
    assert report["parameters"]["amplitude_deg"] == 4.5
    want, dt = closed_form(1, 30 * DEG, 0.7, 4.5 * DEG)
    np.testing.assert_allclose([report["state"][k] for k in ("vr", "vn", "r", "phase")], want, atol=1e-9)
    assert abs(report["flight_times"][0] - dt) < 1e-9
    _, rho, _, mult = ex.classify("exact", 1, 1, 30 * DEG, 0.7, 4.5 * DEG)
    assert abs(report["spectral_radius"] - float(rho)) < 1e-12
    assert abs(np.prod([complex(*z) for z in report["multipliers"]]).real - 0.7**2) < 1e-9


def test_figure_quick_writes_the_comparison_and_its_data(tmp_path):
    from wedgejax.figures import exact as fig

    paths = fig.make(tmp_path, quick=True, fmt="png")
    png = tmp_path / "exact.png"
    assert png in paths and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((tmp_path / "exact.json").read_text())
    rows = data["intervals"]
    assert {(r["theta_deg"], r["e"]) for r in rows} == {(t, e) for t in (20, 30, 40) for e in (0.5, 0.7, 0.9)}
    for r in rows:
        a_min = math.degrees((1 - r["e"]) / (1 + r["e"]) * 2 * math.tan(math.radians(r["theta_deg"])) / math.pi)
        for model in ("small_amplitude", "exact"):
            (lo, hi), = [(iv["lo_deg"], iv["hi_deg"]) for iv in r[model]]
            assert a_min <= lo < hi


# ----------------------------------------------------------------------------------------
# Period-two orbits (Fig. 11) and the plastic impact (e = 0).
# ----------------------------------------------------------------------------------------

analyse_exact = jax.jit(wj.analyse, static_argnums=(0, 1, 2))  # compiled once per (model, n, m)
orbit_jacobian = jax.jit(wj.jacobian)  # the small-amplitude return map's (as in the determinant test)


def two_impacts(x, p):
    return np.asarray(ex.iterate_exact(State.from_vector(jnp.asarray(x)), p, 2)[0].vector())


def test_period_two_orbit_is_a_fixed_point_of_the_exact_map_with_its_multipliers():
    # The experiment's point (Section VI-B): theta = 43 deg, e = 0.5, A = 7.45 deg.
    theta, e, amplitude = 43 * DEG, 0.5, 7.45 * DEG
    a = analyse_exact("exact", 2, 1, theta, e, amplitude)
    small = small_orbit(2, 1, theta, e, amplitude)
    assert bool(a.exists) and bool(small.exists)
    p, x = a.orbit.params, np.asarray(a.state.vector())
    back = two_impacts(x, p)
    np.testing.assert_allclose(wrapped(back - x), 0.0, atol=1e-10 * (1 + np.abs(x).max()))
    # mu = 0 at both impacts: the edge hit is at theta (the geometric angle at the impact point).
    first = step(a.state, p, jnp.int32(0))
    second = step(first.state, p, jnp.int32(1))
    assert int(first.reason) == int(second.reason) == Reason.OK
    assert abs(float(first.mu)) < 1e-12 and abs(float(second.mu)) < 1e-12
    # The exact two-impact Jacobian (jacfwd through the IFT) against central differences of the map.
    jac = np.asarray(jac_two(jnp.asarray(x), p))
    fd = np.empty((4, 4))
    for i in range(4):
        h = 1e-6 * max(1.0, abs(x[i]))
        dx = np.eye(4)[i] * h
        fd[:, i] = wrapped(two_impacts(x + dx, p) - two_impacts(x - dx, p)) / (2 * h)
    np.testing.assert_allclose(jac, fd, atol=1e-6 * np.abs(jac).max())
    z = np.linalg.eigvals(fd)
    np.testing.assert_allclose(np.sort_complex(np.asarray(a.multipliers)), np.sort_complex(z), atol=1e-5)
    # mu = 0 at the steady impacts puts the edges at theta there, so the small-amplitude orbit is an
    # orbit of the exact map (a theorem, docs/exact.md): the same state; the multipliers differ.
    np.testing.assert_allclose(x, np.asarray(small.state.vector()), rtol=1e-12, atol=1e-12)
    rho_exact, rho_small = np.abs(z).max(), np.abs(np.linalg.eigvals(np.asarray(orbit_jacobian(small)))).max()
    assert rho_exact < 1.0 and rho_small < 1.0 and rho_small - rho_exact > 0.2  # both stable


def test_period_two_multipliers_converge_to_the_small_amplitude_ones_where_the_edges_rest_at_impact():
    # The two maps differ only through the edges' angular velocity at the steady impacts,
    # mu_dot* = A omega cos(phi*) (mu* = 0): a perturbed impact time moves the edge by mu_dot* d tau.
    # At theta = 45 deg (rho = 1, V_n^r = V_n^l = V) eq. (53) gives A cos(phi*) = (1 - e)/(1 + e) K:
    # the Jacobians agree at e = 1 and their gap is first order in 1 - e (A fixed: it is not the
    # small parameter).
    theta, amplitude = 45 * DEG, 6 * DEG
    gaps, mult_gaps = [], []
    for one_minus_e in (0.02, 0.01, 0.005, 0.0):
        e = 1.0 - one_minus_e
        a = analyse_exact("exact", 2, 1, theta, e, amplitude)
        js = np.asarray(orbit_jacobian(small_orbit(2, 1, theta, e, amplitude)))
        jx = np.asarray(jac_two(a.state.vector(), a.orbit.params))
        assert bool(a.exists)
        gaps.append(np.abs(jx - js).max() / np.abs(js).max())
        zx, zs = np.linalg.eigvals(jx), np.linalg.eigvals(js)
        mult_gaps.append(abs(np.abs(zx).max() - np.abs(zs).max()))
    slopes = np.diff(np.log(gaps[:3])) / np.diff(np.log([0.02, 0.01, 0.005]))
    assert np.all((slopes > 0.9) & (slopes < 1.1)), slopes
    assert gaps[3] < 1e-12
    assert mult_gaps[0] > mult_gaps[1] > mult_gaps[2] > 1e3 * mult_gaps[3]


def test_plastic_impact_the_ball_leaves_only_where_the_edge_pulls_away_faster_than_gravity():
    # e = 0: after the impact the ball moves with the edge (no relative normal velocity). A contact
    # force cannot pull, so the ball flies off iff its free relative normal acceleration is positive:
    # on the (1, 1) orbit (V_r = 0: no Coriolis term) the edge's deceleration at the contact point,
    # R cos(theta) A omega^2 sin(phi*), must exceed gravity's normal component g sin(theta). With
    # R of (57) and A cos(phi*) = A_min of (58) this is A sin(phi*) > 4 sin^3(theta) / (pi^2 cos(theta)):
    theta = 30 * DEG
    a_min = 2 * math.tan(theta) / math.pi
    a_sep = math.hypot(a_min, 4 * math.sin(theta) ** 3 / (math.pi**2 * math.cos(theta)))
    for amplitude, leaves in ((a_sep * (1 - 3e-3), False), (a_sep * (1 + 3e-3), True), (25 * DEG, True)):
        want, _ = closed_form(1, theta, 0.0, amplitude)
        small = small_orbit(1, 1, theta, 0.0, amplitude)
        a = ex.exact_orbit(1, 1, theta, 0.0, amplitude)
        assert bool(small.exists)  # the small-amplitude model's fixed-wedge flight always leaves
        # The independent simulator: a ball that does not leave is caught inside the edge at once.
        p = exact_params(theta, 0.0, amplitude, want[3], want[3])
        if not leaves:
            assert int(a.reason) == Reason.NOT_LEAVING
            with pytest.raises(RuntimeError, match="does not leave"):
                simulate_states(p, want, 1, dt=1e-4)
            continue
        assert int(a.reason) == Reason.OK
        got = np.asarray(a.state.vector())
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)  # the closed form (55)-(58)
        np.testing.assert_allclose(got, np.asarray(small.state.vector()), rtol=1e-12, atol=1e-12)
        _, _, states = simulate_states(p, want, 2, dt=1e-4)  # the simulator's plastic impacts
        for s in states:
            np.testing.assert_allclose(wrapped(s - want), 0.0, atol=1e-8 * (1 + np.abs(want).max()))
        _, _, reason, mult = ex.classify("exact", 1, 1, theta, 0.0, amplitude)
        assert int(reason) == Reason.OK and abs(np.prod(mult).real) < 1e-12  # det = e^2 = 0


# ----------------------------------------------------------------------------------------
# The fused period-one kernel (wedgejax.kernels_exact) against the plain path, point for point.
# ----------------------------------------------------------------------------------------

# theta 5-60 deg x A 0.5-30 deg: stable and unstable orbits, amplitudes below the minimum (58),
# edges out of range; e = 0 adds the plastic impacts (NOT_LEAVING where the edge does not pull away).
FUSED_THETA = np.linspace(5.0, 60.0, 24) * DEG
FUSED_AMPLITUDE = np.linspace(0.5, 30.0, 30) * DEG
FUSED_E = (0.0, 0.5, 0.9, 1.0)
# The fused radius is the largest root of the same polynomial by another route (the quartic's
# dominant root against every root): a few hundred ulps apart on these grids.
RADIUS_RTOL = 1e6 * float(np.finfo(np.float64).eps)


@functools.cache
def plain_exact(n, m):
    """The plain path, jitted once per orbit: wedgejax.family.analyse point by point (vmapped)."""
    from wedgejax.family import analyse

    def one(theta, e, amplitude):
        r = analyse("exact", n, m, theta, e, amplitude, TWO_PI, G)
        return {"exists": r.exists, "reason": r.reason, "stability": r.stability, "spectral_radius": r.spectral_radius}

    return jax.jit(jax.vmap(one, in_axes=(0, None, 0)))


@functools.cache
def plain_grid(e):
    """The plain path on FUSED_THETA x FUSED_AMPLITUDE at this e (one compilation, shared by the tests)."""
    th, am = np.meshgrid(FUSED_THETA, FUSED_AMPLITUDE, indexing="ij")
    return {k: np.asarray(v).reshape(th.shape) for k, v in plain_exact(1, 1)(th.ravel(), e, am.ravel()).items()}


def assert_same_as_plain(out, want, radius=True, where=""):
    for name in ("exists", "reason", "stability"):
        np.testing.assert_array_equal(np.asarray(out[name]).astype(int), want[name].astype(int),
                                      err_msg=f"{name} {where}")
    if radius:
        got = np.asarray(out["spectral_radius"])
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want["spectral_radius"]), err_msg=where)
        np.testing.assert_allclose(got, want["spectral_radius"], rtol=RADIUS_RTOL, err_msg=where)


def test_fused_exact_kernel_equals_the_plain_path_point_for_point_under_jit_and_vmap():
    """The kernel, jitted and vmapped over e (one program for the four restitutions), against the plain path."""
    from wedgejax import kernels_exact as kex

    kernel = kex.atlas_kernel("exact", 1, 1, radius=True)
    es = jnp.asarray(FUSED_E)
    every = jax.jit(jax.vmap(kernel, in_axes=(None, 0, None, None, None)))(FUSED_THETA, es, FUSED_AMPLITUDE, TWO_PI, G)
    seen_reasons, seen_classes = set(), set()
    for i, e in enumerate(FUSED_E):
        out = {k: v[i] for k, v in every.items()}
        want = plain_grid(e)
        assert out["stability"].shape == (FUSED_THETA.size, FUSED_AMPLITUDE.size)
        assert_same_as_plain(out, want, where=f"e = {e}")
        assert not np.any(out["recomputed"])  # the seed is the orbit: Newton does not iterate here
        seen_reasons |= {int(r) for r in np.unique(want["reason"])}
        seen_classes |= {int(c) for c in np.unique(want["stability"])}
    # The grid decides something: every class, and orbits missing for several reasons.
    assert seen_classes == {Stability.STABLE, Stability.MARGINAL, Stability.UNSTABLE, Stability.NONE}
    assert seen_reasons >= {Reason.OK, Reason.BELOW_MINIMUM_AMPLITUDE, ex.EDGE_OUT_OF_RANGE, Reason.NOT_LEAVING}
    # Without the radius (another program: the roots skipped): test_exact_sweep_uses_the_fused_kernel...


def test_fused_exact_kernel_recomputes_newtons_points_with_the_plain_path(monkeypatch):
    """Where Newton would iterate the kernel hands the point to the plain path: forced here everywhere.

    Through the sweep's block mode, which runs the kernel's two programs (``kernel.stages``): the
    seed's pass on every block, the plain path on the blocks with a flagged point. The kernel
    itself is the same two functions in one program (test above, where nothing is flagged).
    """
    from wedgejax import kernels_exact as kex
    from wedgejax.sweep.engine import map_blocks

    monkeypatch.setattr(kex, "NEWTON_TOLERANCE", -1.0)  # no seed converges: every admissible point flagged
    kernel = kex.atlas_kernel.__wrapped__("exact", 1, 1, radius=True)  # a fresh kernel (the cache holds the usual one)
    calls = []
    finish = kernel.stages.finish
    kernel.stages = kernel.stages._replace(finish=lambda *a: calls.append(1) or finish(*a))
    out, run = map_blocks(kernel, FUSED_THETA, np.array([0.5]), FUSED_AMPLITUDE, (TWO_PI, G), chunk_size=120,
                          progress=False, memory_check=False)
    out = {k: v[:, 0, :] for k, v in out.items()}
    want = plain_grid(0.5)
    # Every orbit that exists was flagged (its seed's flight is admissible) and solved again.
    assert np.any(out["recomputed"]) and np.all(out["recomputed"][want["exists"]])
    assert_same_as_plain(out, want, where="recomputed")
    assert run["chunks"] > 1 and calls  # several blocks, the plain path traced for the flagged ones


def test_exact_sweep_uses_the_fused_kernel_in_blocks_and_equals_the_plain_path(monkeypatch):
    """The sweep without the radius: the kernel's other program (the roots skipped), compiled ahead of
    time per block, gives the plain path's existence, reasons and classes."""
    from wedgejax import kernels_exact as kex
    from wedgejax.sweep import sweep

    es = np.array([0.5, 0.9])
    # No point is flagged on this grid: the plain path's program (most of the kernel) is never run.
    kernel = kex.atlas_kernel("exact", 1, 1, radius=False)
    monkeypatch.setattr(kernel, "stages", kernel.stages._replace(finish=None))  # called: a TypeError
    fused = sweep("exact", 1, 1, FUSED_THETA, es, FUSED_AMPLITUDE, state=False, progress=False, radius=False)
    assert fused.run["recomputed_count"] == 0
    assert fused.metadata.get("kernel") == "atlas-blocks"
    for j, e in enumerate(es):
        want = plain_grid(float(e))
        for name in ("exists", "reason", "stability"):
            np.testing.assert_array_equal(getattr(fused, name)[:, j, :], want[name], err_msg=f"{name} e = {e}")
    assert np.all(np.isnan(fused.spectral_radius))  # not computed
    assert np.any(fused.stable) and np.any(fused.exists & ~fused.stable)
