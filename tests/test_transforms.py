"""jit, vmap and grad of the public functions agree with eager single-point calls; no retracing."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import wedgejax
from wedgejax import orbits as ob
from wedgejax.multipliers import orbit_stability

DEG = np.pi / 180


def _summary(theta, e, amplitude):
    a = wedgejax.analyse("rotational", 1, 1, theta, e, amplitude)
    return jnp.stack([a.spectral_radius, a.stability.astype(float), a.state.phase, a.flight_times[0]])


def test_jit_and_vmap_equal_eager_calls():
    thetas = np.array([20.0, 30.0, 40.0, 60.0]) * DEG
    amps = np.array([5.0, 7.5, 12.0, 30.0]) * DEG
    eager = np.array([np.asarray(_summary(t, 0.5, a)) for t, a in zip(thetas, amps)])
    jitted = np.array([np.asarray(jax.jit(_summary)(t, 0.5, a)) for t, a in zip(thetas, amps)])
    batched = np.asarray(jax.jit(jax.vmap(_summary, (0, None, 0)))(thetas, 0.5, amps))
    np.testing.assert_allclose(jitted, eager, rtol=1e-12, equal_nan=True)
    np.testing.assert_allclose(batched, eager, rtol=1e-12, equal_nan=True)


@pytest.mark.parametrize("family", ["rotational", "linear", "square"])
def test_vmap_over_every_model(family):
    amps = jnp.asarray([0.2, 0.5, 0.9, 1.4])
    f = jax.vmap(lambda a: wedgejax.analyse(family, 3, 2, 35 * DEG, 0.7, a).spectral_radius)
    batched = np.asarray(f(amps))
    eager = np.array([float(wedgejax.analyse(family, 3, 2, 35 * DEG, 0.7, a).spectral_radius) for a in amps])
    np.testing.assert_allclose(batched, eager, rtol=1e-12, equal_nan=True)


def test_grad_of_spectral_radius_matches_finite_differences():
    @jax.jit  # grad through a jitted function; the three evaluations share one program
    def radius(amplitude):
        return orbit_stability(ob.rotational_orbit(1, 1, 30 * DEG, 0.5, amplitude)).spectral_radius

    a, h = 9.0 * DEG, 1e-6
    ad = float(jax.grad(radius)(jnp.asarray(a)))
    fd = (float(radius(a + h)) - float(radius(a - h))) / (2 * h)
    assert ad == pytest.approx(fd, rel=1e-6)
    # jacfwd of the closed-form orbit in all parameters at once.
    state = jax.jacfwd(lambda p: ob.rotational_orbit(1, 1, p[0], p[1], p[2]).state.vector(), )(
        jnp.asarray([30 * DEG, 0.5, a]))
    assert np.all(np.isfinite(np.asarray(state)))


def test_no_retrace_for_new_parameter_values():
    traces = []

    @jax.jit
    def f(theta, e, amplitude):
        traces.append(1)
        return wedgejax.analyse("rotational", 1, 1, theta, e, amplitude).spectral_radius

    for theta, e, a in [(0.5, 0.5, 0.2), (0.6, 0.3, 0.25), (0.7, 0.9, 0.1)]:
        f(jnp.asarray(theta), jnp.asarray(e), jnp.asarray(a))
    assert len(traces) == 1


def test_float64_is_used_when_enabled():
    a = wedgejax.analyse("rotational", 1, 1, 30 * DEG, 0.5, 9 * DEG)
    assert a.spectral_radius.dtype == jnp.float64
