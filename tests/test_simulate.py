"""Simulation: lax.scan iteration against single steps, the wedge-plane picture, no drift, the CLI."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from compiled_orbits import LINEAR, STABILITY

import wedgejax as wj
from wedgejax import simulate as sm
from wedgejax.cli import main
from wedgejax.flight import fly
from wedgejax.impact import rotational_impact
from wedgejax.models import normal_step, rotational_step, step_reason
from wedgejax.params import ElasticCompensation, State
from wedgejax.reasons import Reason

DEG = np.pi / 180
TWO_PI = 2 * np.pi


def _loop(start, params, impacts, step):
    """Reference: the map applied one impact at a time in Python, edges alternating, nothing wrapped."""
    s, t, out, times = start, 0.0, [], []
    for j in range(impacts):
        s, dt = step(s, params, j % 2)
        t += float(dt)
        out.append(np.asarray(s.vector()))
        times.append(t)
    return np.array(out), np.array(times)


def _phase_close(a, b, atol):
    return np.all(np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))) < atol)


@pytest.mark.parametrize("which", ["rotational", "linear", "elastic"])
def test_simulated_sequence_equals_repeated_single_steps(which, rot21):
    if which == "rotational":
        params, step = rot21.params, rotational_step
        start = rot21.state._replace(vn=rot21.state.vn * 1.01, phase=rot21.state.phase + 0.02)
    elif which == "linear":
        orbit = LINEAR(1, 1, 40 * DEG, 0.5, 0.22)
        params, step = orbit.params, normal_step
        start = orbit.state._replace(vr=jnp.asarray(0.05))
    else:  # autonomous law: the phase is inert and only gains pi per impact
        orbit = wj.fixed_period_one(35 * DEG, 10.0, e=0.7)  # elastic compensation sustains it (Section III)
        assert isinstance(orbit.params.law, ElasticCompensation)
        params, step = orbit.params, normal_step
        start = orbit.state._replace(vr=jnp.asarray(0.1))
    n = 30
    sim = sm.simulate(start, params, n)
    ref, ref_times = _loop(start, params, n, step)
    got = np.asarray(sim.states.vector())
    np.testing.assert_allclose(got[:, :3], ref[:, :3], rtol=1e-11, atol=1e-11)
    assert _phase_close(got[:, 3], ref[:, 3], 1e-9)
    assert np.all((got[:, 3] >= 0) & (got[:, 3] < TWO_PI))
    np.testing.assert_allclose(np.asarray(sim.times), ref_times, rtol=1e-12)
    np.testing.assert_allclose(np.cumsum(np.asarray(sim.flight_times)), ref_times, rtol=1e-12)
    assert np.all(np.asarray(sim.reasons) == Reason.OK)
    assert list(np.asarray(sim.edges)) == [1, 0] * (n // 2)


def test_batched_simulation_equals_single_runs_and_vmap(rot21):
    scales = jnp.array([0.98, 1.0, 1.03])
    starts = State(*jnp.broadcast_arrays(*rot21.state._replace(vn=rot21.state.vn * scales)))
    batched = sm.simulate(starts, rot21.params, 12)
    mapped = jax.vmap(lambda s: sm.simulate(s, rot21.params, 12))(starts)
    # Vectorised and scalar transcendental functions may differ in the last bit: compare to 1e-11.
    for i in range(3):
        one = sm.simulate(State(*(leaf[i] for leaf in starts)), rot21.params, 12)
        for a, b, c in zip(batched.states, mapped.states, one.states):
            np.testing.assert_allclose(np.asarray(a[i]), np.asarray(c), rtol=1e-11, atol=1e-11)
            np.testing.assert_allclose(np.asarray(b[i]), np.asarray(c), rtol=1e-11, atol=1e-11)
        np.testing.assert_array_equal(np.asarray(batched.reasons[i]), np.asarray(one.reasons))
    # A batch of parameters with one start broadcasts the start.
    amps = jnp.array([7.45, 7.6]) * DEG
    params = rot21.params._replace(amplitude=amps)
    both = sm.simulate(rot21.state, params, 12)
    for i in range(2):
        one = sm.simulate(rot21.state, rot21.params._replace(amplitude=amps[i]), 12)
        np.testing.assert_allclose(np.asarray(both.states.vn[i]), np.asarray(one.states.vn), rtol=1e-11)


def test_reason_codes_are_sticky_from_the_first_inadmissible_flight(rot21):
    # A slow launch steeply down the edge falls back on the edge it left: the first flight fails.
    bad = State(jnp.asarray(-3.0), jnp.asarray(0.5), jnp.asarray(2.0), jnp.asarray(0.0))
    expected = int(step_reason(bad, rot21.params, 0))
    assert expected != Reason.OK
    sim = sm.simulate(bad, rot21.params, 12)
    assert np.all(np.asarray(sim.reasons) == expected)
    assert np.all(np.isnan(np.asarray(sim.states.vn)))
    # A start that fails later: OK up to the failing impact, that impact's code from there on.
    start = rot21.state._replace(vn=rot21.state.vn * 1.3)
    sim = sm.simulate(start, rot21.params, 30)
    reasons = np.asarray(sim.reasons)
    first = int(np.flatnonzero(reasons != Reason.OK)[0])
    assert np.all(reasons[:first] == Reason.OK)
    before = State(*(leaf[first - 1] for leaf in sim.states)) if first else start
    code = int(step_reason(before, rot21.params, first % 2))
    assert code != Reason.OK and np.all(reasons[first:] == code)
    assert int(sim.reason) == code


def test_parabola_from_the_cartesian_state_lands_on_the_other_edge():
    """Independent of the flight map: a free parabola meets the left edge where and when (2), (5) say."""
    theta, g = 35 * DEG, 9.81
    alpha = np.tan(theta)
    for vr, vn, r in [(0.0, 3.0, 1.0), (-1.2, 4.0, 2.5), (0.8, 2.5, 0.6)]:
        s = State(jnp.asarray(vr), jnp.asarray(vn), jnp.asarray(r), jnp.asarray(0.0))
        f = fly(s.vr, s.vn, s.r, alpha, g)
        p = np.asarray(sm.flight_position(s, theta, g, 0, f.time))
        # On the left edge's line, at distance R' cos(theta) from the vertex.
        left = np.array([-np.sin(theta), np.cos(theta)])
        normal_left = np.array([np.cos(theta), np.sin(theta)])
        assert abs(p @ normal_left) < 1e-12
        assert p @ left == pytest.approx(float(f.r) * np.cos(theta), rel=1e-12)
        # Velocity there: (V_r^-, -|V_n^-|) in the left edge's frame, mirrored.
        _, v0 = sm.cartesian(s, theta, 0)
        v = np.asarray(v0) + np.array([0.0, -g]) * float(f.time)
        assert v @ left == pytest.approx(float(f.vr_minus) * np.cos(theta), rel=1e-12)
        assert v @ normal_left == pytest.approx(-float(f.vn_minus) * np.sin(theta), rel=1e-12)


def test_trajectory_is_continuous_through_the_mirrored_impacts(rot21):
    """Each impact's post-impact Cartesian position (mirrored on left impacts) ends the previous parabola."""
    start = rot21.state._replace(vn=rot21.state.vn * 1.01)
    sim = sm.simulate(start, rot21.params, 12)
    states, times, edges = sm.prepend(start, sim)
    theta, g = rot21.params.theta, rot21.params.g
    for j in range(1, 9):
        before = State(*(leaf[j - 1] for leaf in states))
        after = State(*(leaf[j] for leaf in states))
        end = np.asarray(sm.flight_position(before, theta, g, edges[j - 1], times[j] - times[j - 1]))
        pos, _ = sm.cartesian(after, theta, edges[j])
        np.testing.assert_allclose(end, np.asarray(pos), atol=1e-11)
        assert (end[0] < 0) == (int(edges[j]) == 1)  # left impacts at x < 0
    t = jnp.asarray(np.concatenate([np.asarray(times[1:4]) - 1e-9, np.asarray(times[1:4]) + 1e-9]))
    p = np.asarray(sm.positions_at(states, times, edges, rot21.params, t))
    np.testing.assert_allclose(p[:3], p[3:], atol=1e-7)


def test_drawn_edge_rotation_is_the_sense_of_the_impact_rule(rot21):
    """Reflecting off the edge drawn by edge_segments (rotated by mu, moving at r mu_dot) gives (63)."""
    params = rot21.params
    theta, alpha, e = float(params.theta), float(np.tan(params.theta)), float(params.e)
    t = 0.37  # s, any time: the edge's angle and angular velocity from the drawn segments
    h = 1e-6
    seg = np.asarray(sm.edge_segments(params, jnp.asarray([t - h, t, t + h]), 1.0))
    ang = np.arctan2(seg[:, 0, 1, 0], seg[:, 0, 1, 1])  # angle of the right edge from the vertical
    mu, mu_dot = theta - ang[1], -(ang[2] - ang[0]) / (2 * h)
    phase = float(params.omega) * t
    assert mu == pytest.approx(float(params.amplitude) * (np.sin(phase) - np.sin(float(params.phi_right))), abs=1e-12)
    vr_m, vn_m, R = 0.7, 3.0, 2.0
    u, n = np.array([np.sin(theta), np.cos(theta)]), np.array([-np.cos(theta), np.sin(theta)])
    nq = np.array([-np.cos(ang[1]), np.sin(ang[1])])  # the drawn edge's inward normal
    v_in = vr_m * np.cos(theta) * u - vn_m * np.sin(theta) * n
    w = R * np.cos(theta) * mu_dot * nq  # the edge's material point at the impact
    v_out = v_in - (1 + e) * ((v_in - w) @ nq) * nq
    vr, vn = rotational_impact(vr_m, vn_m, R, mu, mu_dot, alpha, e)
    assert v_out @ u / np.cos(theta) == pytest.approx(float(vr), rel=1e-7)
    assert v_out @ n / np.sin(theta) == pytest.approx(float(vn), rel=1e-7)
    # The left edge turns the same way (the wiper): mirrored, it is the right edge half a period later.
    half = np.pi / float(params.omega)
    seg2 = np.asarray(sm.edge_segments(params, jnp.asarray([t, t + half]), 1.0))
    mu_left = theta - np.arctan2(-seg2[0, 1, 1, 0], seg2[0, 1, 1, 1])
    mu_right_later = theta - np.arctan2(seg2[1, 0, 1, 0], seg2[1, 0, 1, 1])
    shift = float(params.amplitude) * (np.sin(float(params.phi_right)) - np.sin(float(params.phi_left)))
    assert mu_left == pytest.approx(mu_right_later + shift, abs=1e-12)


@pytest.mark.parametrize("which", ["rot11", "rot21"])
def test_dissipative_stable_orbit_stays_on_it_for_ten_thousand_impacts(which, request):
    orbit = request.getfixturevalue(which)
    n = 10_000
    sim = sm.simulate(orbit.state, orbit.params, n)
    dist = np.asarray(sm.distance_to_orbit(sim, orbit))
    assert np.all(np.asarray(sim.reasons) == Reason.OK)
    assert dist.max() < 1e-12
    # Frequency locking (37): every two impacts last n drive periods, so time does not drift either.
    n_drive = {"rot11": 1, "rot21": 2}[which]
    expected = n / 2 * n_drive * TWO_PI / float(orbit.params.omega)
    assert float(sim.times[-1]) == pytest.approx(expected, rel=1e-10)
    last, t, reason = sm.final_state(orbit.state, orbit.params, n)
    np.testing.assert_array_equal(np.asarray(last.vector()), np.asarray(sim.states.vector()[-1]))
    assert int(reason) == Reason.OK and float(t) == float(sim.times[-1])


def test_distance_to_orbit_of_a_perturbed_start_decays_at_the_spectral_radius(rot21):
    radius = float(STABILITY(rot21).spectral_radius)
    start = rot21.state._replace(vn=rot21.state.vn + 1e-5)
    sim = sm.simulate(start, rot21.params, 10_000)  # the length compiled for the no-drift test
    dist = np.asarray(sm.distance_to_orbit(sim, rot21))[1::2]  # one value per period
    rate = np.exp(np.polyfit(np.arange(10, 30), np.log(dist[10:30]), 1)[0])
    assert rate == pytest.approx(radius, rel=0.03)  # a 20-period fit of an oscillating decay


# ----------------------------------------------------------------------------------------
# wedgejax simulate
# ----------------------------------------------------------------------------------------

ARGS = ["simulate", "--model", "rotational", "--theta", "43", "--e", "0.5", "--amplitude", "7.45", "--n", "2",
        "--m", "1"]


def test_cli_simulate_writes_an_npz_that_numpy_alone_reads(tmp_path, capsys, rot21):
    out = tmp_path / "run.npz"
    assert main(ARGS + ["--impacts", "30", "--out", str(out)]) == 0
    capsys.readouterr()
    data = np.load(out, allow_pickle=False)
    meta = json.loads(str(data["metadata"]))
    assert data["states"].shape == (31, 4) and data["times"].shape == (31,) and data["reasons"].shape == (30,)
    np.testing.assert_allclose(data["states"][0], np.asarray(rot21.state.vector()), rtol=1e-14)
    sim = sm.simulate(rot21.state, rot21.params, 30)
    np.testing.assert_allclose(data["states"][1:], np.asarray(sim.states.vector()), rtol=1e-13, atol=1e-13)
    assert np.all(data["reasons"] == 0) and meta["reason"] == "ok" and meta["completed_impacts"] == 30
    assert meta["theta_deg"] == 43.0 and meta["period"] == 2 and data["distance"].max() < 1e-12


def test_cli_simulate_perturbation_and_its_decay(capsys, rot21):
    assert main(ARGS + ["--impacts", "100", "--perturb", "1e-4", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    direction = np.asarray(report["perturb_direction"])
    assert np.linalg.norm(direction) == pytest.approx(1.0)
    scale = np.array([rot21.state.vn, rot21.state.vn, rot21.state.r, 1.0])
    assert report["distance_start"] == pytest.approx(1e-4 * np.max(np.abs(direction) / scale), rel=1e-6)
    assert report["decay_per_period"] == pytest.approx(report["spectral_radius"], rel=0.02)
    # 50 periods at the spectral radius, within the oscillation of a complex pair (a factor < 10).
    assert report["distance_end"] < 10 * report["distance_start"] * report["spectral_radius"] ** 50


@pytest.mark.parametrize("extra, needle", [
    (["--impacts", "0"], "--impacts"),
    (["--out", "run.txt"], ".npz"),
    (["--start", "1,2"], "--start"),
    (["--amplitude", "1"], "does not exist"),
])
def test_cli_simulate_bad_input_is_one_line(capsys, extra, needle):
    argv = ARGS + extra if "--amplitude" not in extra else ARGS[:7] + extra + ARGS[9:]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("wedgejax simulate: error:") and needle in err and "\n" not in err


def test_cli_seed_outside_64_bits_is_refused_in_one_line(capsys):
    """``--seed`` beyond a 64-bit integer (found by the hostile CLI test: an OverflowError) names the value."""
    from wedgejax.cli import main

    assert main(["simulate", "--impacts", "3", "--perturb", "1e-4", "--seed", "99999999999999999999"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'99999999999999999999'" in err and "--seed" in err
    assert main(["simulate", "--impacts", "3", "--perturb", "1e-4", "--seed", str(2**63 - 1), "--json"]) == 0
