"""A user's own map through the whole package, checked against published bifurcation points.

* Henon map ``(x, y) -> (1 - a x^2 + y, b x)``: the fixed point flips at ``a = 3 (1 - b)^2 / 4``
  (Henon 1976; e.g. Kuznetsov, Elements of Applied Bifurcation Theory, Ex. 4.x), and the period-two
  orbit born there is ``x = ((1 - b) +/- sqrt(4 a - 3 (1 - b)^2)) / (2 a)``.
* Delayed logistic map ``(x, y) -> (r x (1 - y), x)``: Neimark-Sacker at ``r = 2`` with multipliers
  ``exp(+/- i pi / 3)`` (Maynard Smith 1968; Kuznetsov, Sec. 4.7).

Nothing here knows the maps beyond the closed forms above: orbits, Jacobians, classes, margins,
sweeps, simulation and basins all come from the package's generic code.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wedgejax import polynomial, simulate
from wedgejax.basins import Label, classify
from wedgejax.multipliers import Stability, jacobian, orbit_stability
from wedgejax.orbits import find_orbit
from wedgejax.protocol import Model
from wedgejax.sweep import map_grid
from wedgejax.usermap import UserMap, fixed_point

B = 0.3
A_FLIP = 3 * (1 - B) ** 2 / 4  # 0.3675


def henon(x, p):
    return jnp.stack([1.0 - p["a"] * x[0] ** 2 + x[1], p["b"] * x[0]]), jnp.int32(0)


def delayed_logistic(x, p):
    return jnp.stack([p["r"] * x[0] * (1.0 - x[1]), x[0]]), jnp.int32(0)


def henon_map(a, b=B):
    return UserMap(henon, 2, {"a": jnp.asarray(a, float), "b": jnp.asarray(b, float)}, names=("x", "y"))


def logistic_map(r):
    return UserMap(delayed_logistic, 2, {"r": jnp.asarray(r, float)}, names=("x", "y"))


def henon_fixed_point(a, b=B):
    x = (-(1 - b) + np.sqrt((1 - b) ** 2 + 4 * a)) / (2 * a)
    return np.array([x, b * x])


@jax.jit
def henon_analysis(a, seed):
    model = henon_map(a)
    orbit = find_orbit(model, model.state_from_vector(seed), 1, tie_offsets=False)
    return orbit, orbit_stability(orbit)


def test_a_user_map_is_a_model():
    assert isinstance(henon_map(0.2), Model)
    assert henon_map(0.2).active_coordinates == 2


def test_henon_fixed_point_and_its_jacobian(fd_jacobian):
    for a in (0.1, 0.3, 0.5):
        orbit, _ = henon_analysis(a, jnp.asarray(henon_fixed_point(a) + 0.05))
        x = np.asarray(orbit.state.vector())
        np.testing.assert_allclose(x, henon_fixed_point(a), atol=1e-13)
        jac = np.asarray(jacobian(orbit))
        np.testing.assert_allclose(jac, [[-2 * a * x[0], 1.0], [B, 0.0]], atol=1e-13)
        step = lambda v, a=a: np.asarray(henon(jnp.asarray(v), {"a": a, "b": B})[0])  # noqa: E731
        np.testing.assert_allclose(jac, fd_jacobian(step, x), atol=1e-8)


def test_henon_flip_is_at_three_quarters_one_minus_b_squared():
    # Below the flip the fixed point is stable, above it unstable, and the flip margin det(I + J)
    # vanishes at the published value: located by Newton on a with derivatives through the solve.
    seed = jnp.asarray(henon_fixed_point(A_FLIP))
    for a, cls in ((0.9 * A_FLIP, Stability.STABLE), (1.1 * A_FLIP, Stability.UNSTABLE)):
        assert int(henon_analysis(a, seed)[1].stability) == cls

    def margin(a):
        return polynomial.flip_margin(henon_analysis(a, seed)[1].polynomial)

    a = 0.3
    for _ in range(8):
        a = a - float(margin(a)) / float(jax.grad(margin)(a))
    assert abs(a - A_FLIP) < 1e-12
    z = np.asarray(henon_analysis(a, seed)[1].multipliers)
    assert np.min(np.abs(z + 1.0)) < 1e-10


def test_henon_period_two_orbit_beyond_the_flip():
    a = 1.2 * A_FLIP
    model = henon_map(a)
    fixed = fixed_point(model, henon_fixed_point(a))
    w, v = np.linalg.eig(np.asarray(jacobian(fixed)))
    flip = np.real(v[:, np.argmin(np.real(w))])  # the direction of the multiplier below -1
    seed = np.asarray(fixed.state.vector()) + 0.45 * flip / flip[0]
    two = fixed_point(model, seed, k=2)
    x = float(two.state.x)
    root = np.sqrt(4 * a - 3 * (1 - B) ** 2)
    assert min(abs(x - ((1 - B) + root) / (2 * a)), abs(x - ((1 - B) - root) / (2 * a))) < 1e-12
    assert int(orbit_stability(two).stability) == Stability.STABLE  # born stable: a supercritical flip


def test_delayed_logistic_neimark_sacker_at_r_2():
    @jax.jit  # one program for every r (eager calls would trace the Newton solve each time)
    def analysis(r):
        model = logistic_map(r)
        orbit = fixed_point(model, jnp.asarray([0.4, 0.4]))
        return orbit, orbit_stability(orbit)

    orbit, mult = analysis(2.0)
    np.testing.assert_allclose(np.asarray(orbit.state.vector()), [0.5, 0.5], atol=1e-13)
    z = np.sort_complex(np.asarray(mult.multipliers))
    np.testing.assert_allclose(z, np.sort_complex(np.exp([-1j * np.pi / 3, 1j * np.pi / 3])), atol=1e-12)
    assert int(analysis(1.9)[1].stability) == Stability.STABLE
    assert int(analysis(2.1)[1].stability) == Stability.UNSTABLE

    def margin(r):
        return polynomial.neimark_sacker_margin(analysis(r)[1].polynomial)

    step = jax.jit(lambda r: r - margin(r) / jax.grad(margin)(r))
    r = 1.8
    for _ in range(8):
        r = float(step(r))
    assert abs(r - 2.0) < 1e-12


def test_a_sweep_of_a_user_map_changes_class_at_the_flip():
    seed = jnp.asarray(henon_fixed_point(A_FLIP))

    def point(a, b):
        model = UserMap(henon, 2, {"a": a, "b": b})
        orbit = find_orbit(model, model.state_from_vector(seed), 1, tie_offsets=False)
        return {"stability": orbit_stability(orbit).stability}

    a = np.linspace(0.2, 0.5, 61)
    results, _ = map_grid(point, (a, np.array([B])), progress=False)
    cls = results["stability"][:, 0]
    assert np.all(cls[a < A_FLIP - 1e-9] == Stability.STABLE)
    assert np.all(cls[a > A_FLIP + 1e-9] == Stability.UNSTABLE)


def test_simulation_and_basins_of_a_user_map():
    a = 0.2
    model = henon_map(a)
    orbit = fixed_point(model, henon_fixed_point(a))
    start = model.state_from_vector(jnp.asarray(henon_fixed_point(a) + [0.05, -0.02]))
    sim = simulate.simulate(start, model, 200)
    np.testing.assert_allclose(np.asarray(sim.states.vector()[-1]), henon_fixed_point(a), atol=1e-12)
    # Starts near the fixed point converge to it; a far one escapes to infinity (NaN: NOT_FINITE).
    starts = model.state_from_vector(jnp.asarray([[0.5, 0.1], [0.7, 0.2], [30.0, 0.0]]))
    labels = np.asarray(classify(starts, orbit, impacts=200, mirror=False).label)
    assert list(labels) == [Label.TARGET, Label.TARGET, Label.ESCAPED]


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_user_map_in_both_precisions(dtype):
    # float32 answers agree with float64 to float32 accuracy (Newton's tolerance scales with eps).
    model = UserMap(henon, 2, {"a": jnp.asarray(0.2, dtype), "b": jnp.asarray(B, dtype)})
    orbit = find_orbit(model, model.state_from_vector(jnp.asarray([0.6, 0.2], dtype)), 1, tie_offsets=False)
    assert bool(orbit.exists)
    tol = 50 * float(jnp.finfo(dtype).eps)
    np.testing.assert_allclose(np.asarray(orbit.state.vector(), float), henon_fixed_point(0.2), rtol=tol, atol=tol)
