"""Perturbation decay (the paper's Fig. 11 method) and Lyapunov exponents against the multipliers."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from compiled_orbits import LINEAR, ROTATIONAL, STABILITY

import wedgejax as wj
from wedgejax.lyapunov import lyapunov_exponent, lyapunov_map
from wedgejax.models import BallState
from wedgejax.orbits import Orbit
from wedgejax.params import State
from wedgejax.reasons import Reason
from wedgejax.simulate import perturbation_decay

DEG = np.pi / 180


def ball_orbit(e, amplitude, omega=2 * np.pi, g=9.81):
    """Holmes' period-one bouncing-ball orbit, written out: flight 2 v / g = 2 pi / omega, and
    v = e v + (1 + e) A omega cos(phi) on the decelerating branch."""
    v = np.pi * g / omega
    phi = np.arccos((1 - e) * v / ((1 + e) * amplitude * omega))
    params = wj.BouncingBall(*(jnp.asarray(x) for x in (e, amplitude, omega, g)))
    return Orbit(BallState(jnp.asarray(v), jnp.asarray(phi)), jnp.asarray([2 * v / g]), params, jnp.int32(0))


@pytest.fixture(scope="module")
def orbits():
    return {"rot11": ROTATIONAL(1, 1, 43 * DEG, 0.5, 15 * DEG), "rot21": ROTATIONAL(2, 1, 43 * DEG, 0.5, 7.45 * DEG),
            "lin11": LINEAR(1, 1, 40 * DEG, 0.5, 0.22),
            "unstable": ROTATIONAL(1, 1, 30 * DEG, 0.5, 12 * DEG)}


def radius_of(orbit):
    return float(STABILITY(orbit).spectral_radius)


# The fit over W = 3/4 of the periods differs from log(rho) by the oscillation of the log distance
# (complex multipliers; its range is a few units) over W, plus the decay of the second multiplier's
# share, (rho_2 / rho_1)^(P/4): for these orbits rho_2 / rho_1 >= 0.98 (lin11), so at P = 240 both
# terms are below 0.5 %; 1 % leaves a factor 2.
PERIODS, TOLERANCE = 240, 0.01


@pytest.mark.parametrize("name", ["rot11", "rot21", "lin11"])  # the ball: against sqrt(e) below
def test_perturbation_decay_equals_the_spectral_radius_on_stable_orbits(orbits, name):
    orbit = orbits[name]
    radius = radius_of(orbit)
    assert radius < 1.0
    assert float(perturbation_decay(orbit, periods=PERIODS)) == pytest.approx(radius, rel=TOLERANCE)


def test_perturbation_decay_of_an_unstable_orbit_is_its_growth_rate(orbits):
    orbit = orbits["unstable"]  # (1, 1) at theta = 30 deg, A = 12 deg: spectral radius ~1.9
    radius = radius_of(orbit)
    assert radius > 1.5
    assert float(perturbation_decay(orbit, periods=PERIODS)) == pytest.approx(radius, rel=TOLERANCE)


def test_bouncing_ball_and_square_wedge_decay_at_sqrt_e():
    """Closed form, no Jacobian: a complex pair of a map with determinant e has modulus sqrt(e).

    The square wedge with linear actuation is two decoupled bouncing balls (Proposition 3), each
    bouncing once per period of the (2, 1) orbit.
    """
    for e, amplitude in [(0.5, 0.32), (0.8, 0.15)]:  # both with complex multipliers (Holmes' stable band)
        ball = ball_orbit(e, amplitude)
        assert float(perturbation_decay(ball, periods=PERIODS)) == pytest.approx(np.sqrt(e), rel=TOLERANCE)
        exponent = lyapunov_exponent(ball.state, ball.params, 2000, 400)
        assert float(exponent.exponent) == pytest.approx(0.5 * np.log(e), abs=3e-3)
    square = jax.jit(wj.square_orbit, static_argnums=(0, 1))(2, 1, 0.7, 0.24)
    assert float(perturbation_decay(square, periods=PERIODS)) == pytest.approx(np.sqrt(0.7), rel=TOLERANCE)


# Averaging log growth over N impacts after the transient: the oscillation of a complex pair and
# the transient of the starting direction bias it by O(1 / N); at N = 1600 that is below 1e-3.
@pytest.mark.parametrize("name", ["rot11", "rot21", "lin11"])
def test_lyapunov_exponent_is_log_spectral_radius_per_impact(orbits, name):
    orbit = orbits[name]
    result = lyapunov_exponent(orbit.state, orbit.params, 2000, 400)
    assert int(result.reason) == Reason.OK
    assert float(result.exponent) * orbit.period == pytest.approx(np.log(radius_of(orbit)), abs=3e-3)


def test_lyapunov_map_is_the_pointwise_exponent_and_matches_the_multipliers():
    theta = np.array([40.0, 43.0]) * DEG
    amplitude = np.array([10.0, 15.0]) * DEG
    lm = lyapunov_map("rotational", 1, 1, theta[:, None], 0.5, amplitude[None, :], impacts=2000, transient=400,
                      stability=False)  # the multipliers come from STABILITY below (compiles faster)
    assert lm.exponent.shape == (2, 2) and lm.period == 1
    for i in range(2):
        for j in range(2):
            orbit = ROTATIONAL(1, 1, float(theta[i]), 0.5, float(amplitude[j]))
            stab = STABILITY(orbit)
            assert bool(lm.orbit_exists[i, j]) == bool(orbit.exists)
            if not bool(orbit.exists):
                assert np.isnan(lm.exponent[i, j])
                continue
            direction = jnp.array([1.0, -0.5, 0.25, 0.75])
            start = State.from_vector(orbit.state.vector() + 1e-6 * direction / jnp.linalg.norm(direction))
            one = lyapunov_exponent(start, orbit.params, 2000, 400)
            assert float(lm.exponent[i, j]) == pytest.approx(float(one.exponent), rel=1e-9, abs=1e-12)
            if int(stab.stability) == wj.Stability.STABLE:
                assert float(lm.exponent[i, j]) == pytest.approx(np.log(float(stab.spectral_radius)), abs=3e-3)
    assert np.all(np.asarray(lm.stability) == -1) and np.all(np.isnan(lm.spectral_radius))
    assert np.isfinite(lm.exponent).sum() >= 2
