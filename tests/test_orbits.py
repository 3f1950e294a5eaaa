"""Closed-form orbits are fixed points of their maps; existence conditions; Newton on the map."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wedgejax import orbits as ob
from wedgejax.models import iterate
from wedgejax.newton import wrap_angle
from wedgejax.params import FixedEdges, State
from wedgejax.reasons import Reason

DEG = np.pi / 180


def fixed_point_residual(orbit):
    """Relative residual of P^k(x) - x on the active coordinates (phase difference wrapped)."""
    nxt, times = iterate(orbit.state, orbit.params, orbit.period)
    x, y = np.asarray(orbit.state.vector()), np.asarray(nxt.vector())
    d = ob.active_coordinates(orbit.params)
    diff = y - x
    diff[3] = float(wrap_angle(diff[3]))
    scale = np.max(np.abs(x[:3]))
    residual = np.max(np.abs(diff[:d] / np.r_[scale, scale, scale, np.pi][:d]))
    return residual, np.asarray(times)


def assert_fixed(orbit, tol=1e-10):
    assert bool(orbit.exists), Reason(int(orbit.reason)).text
    residual, times = fixed_point_residual(orbit)
    assert residual <= tol
    np.testing.assert_allclose(times, np.asarray(orbit.flight_times), rtol=1e-10)


@pytest.mark.parametrize("theta_deg", [10.0, 30.0, 45.0, 60.0, 85.0])
@pytest.mark.parametrize("energy", [0.5, 4.0])
def test_fixed_period_one_is_fixed(theta_deg, energy):
    orbit = ob.fixed_period_one(theta_deg * DEG, energy)
    assert_fixed(orbit)
    assert_fixed(orbit._replace(params=orbit.params._replace(law=FixedEdges())))
    # Energy (4) of the state equals the requested energy.
    from wedgejax.flight import energy as energy_of

    s = orbit.state
    assert float(energy_of(s.vr, s.vn, s.r, np.tan(theta_deg * DEG), 9.81)) == pytest.approx(energy, rel=1e-13)


@pytest.mark.parametrize("theta_deg", [15.0, 30.0, 40.0, 55.0, 70.0])
@pytest.mark.parametrize("tau", [0.8, 0.95, 1.1, 1.3])
@pytest.mark.parametrize("e", [1.0, 0.6])
def test_period_two_is_fixed_where_it_exists(theta_deg, tau, e):
    theta = theta_deg * DEG
    orbit = ob.period_two_tau(theta, tau, 2.0, e=e)
    a2 = np.tan(theta) ** 2
    # Existence condition written out independently: both flight times (30) and R* (28) positive.
    dt_ok = (a2 * tau - 1) / (a2**2 - 1) > 0 and (a2 - tau) / (a2**2 - 1) > 0
    r_ok = (1 + a2) ** 2 * tau - a2 * (1 + tau) ** 2 > 0
    assert bool(orbit.exists) == (dt_ok and r_ok)
    if orbit.exists:
        assert_fixed(orbit)


def test_square_period_two_is_fixed():
    for vr in [-1.5, 0.0, 0.7, 1.9]:
        orbit = ob.square_period_two(2.0, vr)
        assert_fixed(orbit)
    assert not bool(ob.square_period_two(2.0, 2.5).exists)


@pytest.mark.parametrize("nm", [(1, 1), (2, 1), (2, 2), (3, 1), (3, 2), (4, 2), (5, 3)])
@pytest.mark.parametrize("model", ["linear", "rotational"])
def test_square_wedge_orbits_are_fixed(nm, model):
    n, m = nm
    amplitude = 0.6 if model == "rotational" else 1.2
    orbit = ob.square_orbit(n, m, 0.6, amplitude, model=model)
    assert orbit.period == (1 if n == 2 * m - 1 else 2)
    assert_fixed(orbit)


@pytest.mark.parametrize("model", ["linear", "rotational"])
def test_square_orbit_with_traced_n_and_m_is_the_static_orbit(model):
    """One compiled program per period, n and m traced (Fig. 8's kernel), against n and m as constants.

    The same existence, reasons and classes; the state to a few ulps (XLA folds the constants'
    arithmetic its own way); the spectral radius to rounding, where the square wedge's double
    multipliers allow it (any root finder is only sqrt(eps) accurate there: tests/test_compiler.py).
    """
    from wedgejax.multipliers import orbit_stability

    amplitude = 0.6 if model == "rotational" else 1.2
    es = jnp.linspace(0.1, 0.95, 7)

    def classes(n, m, period_one):
        def one(e):
            o = ob.square_orbit(n, m, e, amplitude, model=model, period_one=period_one)
            mult = orbit_stability(o)
            return o.state.vector(), o.flight_times, o.reason, mult.stability, mult.spectral_radius

        return jax.vmap(one)(es)

    traced = {p: jax.jit(lambda n, m, p=p: classes(n, m, p)) for p in (True, False)}
    for n, m in [(3, 2), (4, 2)]:  # one of each period against its own program
        got = [np.asarray(v) for v in traced[n == 2 * m - 1](float(n), float(m))]
        want = [np.asarray(v) for v in jax.jit(lambda: classes(n, m, None))()]  # n, m: constants of the program
        where = f"{model} ({n}, {m})"
        for i in (2, 3):  # reason, stability
            np.testing.assert_array_equal(got[i], want[i], err_msg=where)
        for i in (0, 1):  # state, flight times
            np.testing.assert_allclose(got[i], want[i], rtol=8 * np.finfo(float).eps, atol=1e-15, err_msg=where)
        np.testing.assert_allclose(got[4], want[4], rtol=10 * np.sqrt(np.finfo(float).eps), err_msg=where)
        assert np.any(want[2] == Reason.OK), where  # some orbits exist: not a comparison of NaNs
    for n, m in [(1, 1), (2, 1)]:  # other orbits of each period: the same two programs
        assert np.any(np.asarray(traced[n == 2 * m - 1](float(n), float(m))[2]) == Reason.OK)
    assert traced[True]._cache_size() == traced[False]._cache_size() == 1
    with pytest.raises(ValueError, match="period_one"):
        ob.square_orbit(2, 1, 0.5, amplitude, model=model, period_one=True)  # (2, 1) is period two


def test_square_steady_state_equals_general_family_at_45_degrees():
    for n, m in [(1, 1), (2, 1), (3, 2), (4, 3)]:
        a = ob.square_steady_state(n, m, 5.0)
        b = ob.steady_state(n, m, 1.0, np.pi / 4, 5.0)
        np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-12, atol=1e-12)


def test_general_family_agrees_with_period_two_closed_form():
    """(44)-(51) with any rho is the period-two orbit (20)-(30) of its normal velocities."""
    for theta_deg, rho in [(30.0, 1.1), (40.0, 0.9), (60.0, 1.05)]:
        st = ob.steady_state(2, 1, rho, theta_deg * DEG, 2 * np.pi)
        p2 = ob.period_two(theta_deg * DEG, st.vn_right, st.vn_left)
        np.testing.assert_allclose(float(p2.state.vr), float(st.vr), rtol=1e-12)
        np.testing.assert_allclose(float(p2.state.r), float(st.r), rtol=1e-12)
        np.testing.assert_allclose(np.asarray(p2.flight_times), [float(st.dt_right), float(st.dt_left)], rtol=1e-12)


def test_rotational_period_one_closed_form_matches_family():
    for m in (1, 2, 3):
        for theta_deg in (20.0, 45.0, 70.0):
            a = ob.rotational_period_one_closed_form(m, theta_deg * DEG, 3.0)
            b = ob.steady_state(2 * m - 1, m, 1.0, theta_deg * DEG, 3.0)
            np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("m", [1, 2])
@pytest.mark.parametrize("theta_deg", [20.0, 35.0, 50.0, 75.0])
def test_rotational_period_one_phase_and_minimum_amplitude(m, theta_deg):
    theta, e = theta_deg * DEG, 0.4
    a_min = float(ob.rotational_minimum_amplitude(m, theta, e))
    # (58): cos(phi*) = (1-e)/(1+e) 2 alpha / (A (2m-1) pi).
    amplitude = 1.7 * a_min
    orbit = ob.rotational_orbit(2 * m - 1, m, theta, e, amplitude)
    assert_fixed(orbit)
    expected = np.arccos((1 - e) / (1 + e) * 2 * np.tan(theta) / (amplitude * (2 * m - 1) * np.pi))
    assert float(orbit.state.phase) == pytest.approx(expected, rel=1e-12)
    assert int(ob.rotational_orbit(2 * m - 1, m, theta, e, a_min * (1 - 1e-9)).reason) == Reason.BELOW_MINIMUM_AMPLITUDE
    assert bool(ob.rotational_orbit(2 * m - 1, m, theta, e, a_min * (1 + 1e-9)).exists)


def test_linear_period_one_is_fixed_and_needs_enough_amplitude():
    theta, e, omega = 30 * DEG, 0.5, 2 * np.pi
    st = ob.steady_state(1, 1, 1.0, theta, omega)
    # s_dot = (1-e)/(1+e) V* (9) must be reachable: A omega / sin(theta) >= s_dot.
    a_min = (1 - e) / (1 + e) * float(st.vn_right) * np.sin(theta) / omega
    assert not bool(ob.linear_orbit(1, 1, theta, e, 0.99 * a_min).exists)
    assert_fixed(ob.linear_orbit(1, 1, theta, e, 1.5 * a_min))


def test_nonsquare_period_two_rho_solves_the_phase_relation():
    """Fig. 11's (2,1) orbit at 43 deg: rho from (52), then a fixed point of the map."""
    for model in ("rotational", "linear"):
        amplitude = 7.45 * DEG if model == "rotational" else 0.9
        orbit = (ob.rotational_orbit if model == "rotational" else ob.linear_orbit)(2, 1, 43 * DEG, 0.5, amplitude)
        assert_fixed(orbit, tol=1e-10)
        # rho != 1 away from the square wedge: the two flights are not in the ratio 1:3.
        ratio = float(orbit.flight_times[0] / orbit.flight_times[1])
        assert abs(ratio - 1 / 3) > 1e-3


def test_newton_finds_the_orbit_from_a_perturbed_seed():
    orbit = ob.rotational_orbit(2, 1, 43 * DEG, 0.5, 7.45 * DEG)
    seed = State(*(s * (1 + 0.02 * k) for k, s in enumerate(orbit.state, start=1)))
    found = ob.find_orbit(orbit.params, seed, 2)
    assert bool(found.exists)
    np.testing.assert_allclose(np.asarray(found.state.vector()), np.asarray(orbit.state.vector()),
                               rtol=1e-9, atol=1e-10)
    assert abs(float(wrap_angle(found.params.phi_left - orbit.params.phi_left))) < 1e-9


def test_newton_reports_non_convergence():
    # No period-one orbit below the minimum amplitude: Newton from the nearest valid state fails.
    good = ob.rotational_orbit(1, 1, 30 * DEG, 0.5, 10 * DEG)
    a_min = float(ob.rotational_minimum_amplitude(1, 30 * DEG, 0.5))
    params = good.params._replace(amplitude=jnp.asarray(0.5 * a_min))
    found = ob.find_orbit(params, good.state, 1)
    assert int(found.reason) == Reason.NOT_CONVERGED
    assert np.all(np.isnan(np.asarray(found.state.vector())))


def test_newton_solution_is_differentiable_by_the_implicit_function_theorem():
    """d phi*/dA through the Newton solve equals the derivative of the closed form (58)."""
    theta, e = 30 * DEG, 0.5
    base = ob.rotational_orbit(1, 1, theta, e, 10 * DEG)

    def phase_by_newton(amplitude):
        params = base.params._replace(amplitude=amplitude)
        return ob.find_orbit(params, base.state, 1).state.phase

    def phase_closed(amplitude):
        return ob.rotational_orbit(1, 1, theta, e, amplitude).state.phase

    a = jnp.asarray(10 * DEG)
    d_newton = float(jax.grad(phase_by_newton)(a))
    d_closed = float(jax.grad(phase_closed)(a))
    c = (1 - e) / (1 + e) * 2 * np.tan(theta) / np.pi
    d_exact = c / (float(a) ** 2 * np.sqrt(1 - (c / float(a)) ** 2))  # d/dA arccos(c/A)
    assert d_newton == pytest.approx(d_exact, rel=1e-8)
    assert d_closed == pytest.approx(d_exact, rel=1e-10)


def test_table_one():
    rows = {(r["n"], r["m"]): r for r in ob.table_one(5)}
    # The entries the paper prints (Table I and Fig. 8's captions).
    printed = {(1, 1): "1:1", (2, 1): "1:3", (2, 2): "3:1", (3, 1): "1:5", (3, 2): "1:1", (3, 3): "5:1",
               (4, 2): "3:5", (4, 3): "5:3"}
    for key, ratio in printed.items():
        assert rows[key]["ratio"] == ratio
    assert len(rows) == 15
    # The ratio is the ratio of the orbit's flight times.
    for (n, m), row in rows.items():
        st = ob.square_steady_state(n, m, 2.0)
        a, b = map(int, row["ratio"].split(":"))
        assert float(st.dt_right / st.dt_left) == pytest.approx(a / b, rel=1e-12)
        assert row["period_one"] == (n == 2 * m - 1)


def test_rho_solve_finds_roots_next_to_the_existence_edge():
    """Fig. 11's lower edge: the (2,1) orbit exists on the whole amplitude range above its edge."""
    amps = jnp.asarray(np.linspace(7.45, 7.6, 7) * DEG)
    orbits = jax.jit(jax.vmap(lambda a: ob.rotational_orbit(2, 1, 43 * DEG, 0.5, a)))(amps)
    assert np.all(np.asarray(orbits.exists))
    nxt, _ = jax.vmap(lambda o: iterate(o.state, o.params, 2))(orbits)
    diff = np.array(nxt.vector() - orbits.state.vector())
    diff[:, 3] = np.asarray(wrap_angle(diff[:, 3]))
    assert np.max(np.abs(diff[:, :3]) / np.asarray(orbits.state.vn)[:, None]) < 1e-10
    assert np.max(np.abs(diff[:, 3])) < 1e-10


def test_rho_solve_keeps_the_orbit_identity():
    """At 45 deg the (3,1) family meets the (3,2) orbit at rho = 3: never return that one as (3,1)."""
    amps = jnp.asarray(np.linspace(5.0, 30.0, 11) * DEG)
    orbits = jax.jit(jax.vmap(lambda a: ob.rotational_orbit(3, 1, 45 * DEG, 0.02, a)))(amps)
    exists = np.asarray(orbits.exists)
    assert exists.any()
    ratio = np.asarray(orbits.flight_times[:, 0] / orbits.flight_times[:, 1])[exists]
    np.testing.assert_allclose(ratio, 1 / 5, rtol=1e-6)
    assert set(np.asarray(orbits.reason)[~exists]) <= {Reason.NO_SOLUTION, Reason.BELOW_MINIMUM_AMPLITUDE}


def test_square_rotational_family_is_the_rho_one_orbit_of_fig_8():
    """``square-rotational``: the rotational wedge at 45 deg with rho = 1 (38), whatever theta is asked.

    Its orbits are fixed points of their maps; where the general rotational family's solve of (52)
    at 45 deg lands on the rho = 1 orbit too (equal flight times), both give the same class; for
    (3, 1) that solve finds another orbit (rho = 3, docs), the family keeps rho = 1.
    """
    from wedgejax import registry
    from wedgejax.cli import main
    from wedgejax.family import analyse

    family = registry.get("square-rotational")
    assert "square-rotational" in registry.names() and family.amplitude_unit == "rad" and not family.uses_theta
    assert main(["orbit", "--model", "square-rotational", "--theta", "30", "--n", "2", "--m", "1"]) == 2  # refused
    same = 0
    for n, m, e, amp in [(2, 1, 0.8, 10 * DEG), (4, 2, 0.8, 4 * DEG), (3, 1, 0.8, 10 * DEG)]:
        orbit = family.orbit(n, m, 0.3, e, amp)  # theta = 0.3 rad is ignored
        assert float(orbit.params.theta) == pytest.approx(np.pi / 4, abs=1e-15)
        assert_fixed(orbit)
        times = np.asarray(orbit.flight_times)
        assert times[0] == pytest.approx(np.asarray(ob.square_orbit(n, m, e, amp, model="rotational").flight_times)[0])
        general = analyse("rotational", n, m, np.pi / 4, e, amp)
        mine = analyse("square-rotational", n, m, 1.0, e, amp)
        if np.allclose(np.asarray(general.flight_times), times, rtol=1e-9):
            assert int(general.stability) == int(mine.stability)
            same += 1
        else:
            assert (n, m) == (3, 1)
    assert same >= 2
