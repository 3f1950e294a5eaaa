"""Direct calls of the public functions run as one compiled program (wedgejax.compiled).

Independent references: a trace counter (how often JAX traced the function), the map itself (the
orbit of a compiled call is a fixed point of the return map), central finite differences of direct
calls against ``jax.grad``, and the function run operation by operation (``.uncompiled``).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import wedgejax as wj
from wedgejax.compiled import compiled, operation_by_operation
from wedgejax.models import iterate
from wedgejax.usermap import UserMap, fixed_point

DEG = np.pi / 180


def test_equal_signatures_share_one_program_and_traced_calls_are_inlined():
    traces = []

    @compiled("k")
    def f(x, scale, k=2):
        traces.append(k)
        return scale * x**k

    x = jnp.linspace(0.0, 1.0, 5)
    np.testing.assert_allclose(f(x, 0.5), 0.5 * np.asarray(x) ** 2)
    f(x, np.float64(0.7))  # a Python float and a NumPy scalar: one program
    f(x, scale=jnp.float64(0.9), k=2)  # by keyword
    assert traces == [2]
    f(x, 0.5, k=3)  # another static value: a second program
    assert traces == [2, 3]
    # Inside the caller's jit (a staged program) the function is traced as it is, into the caller's program.
    before = len(traces)
    jaxpr = jax.make_jaxpr(lambda s: f(x, s))(0.5)
    assert not any(eqn.primitive.name in ("pjit", "jit") for eqn in jaxpr.eqns)
    jaxpr = jax.make_jaxpr(jax.grad(lambda s: f(x, s).sum()))(0.5)  # grad inside a staged program too
    assert not any(eqn.primitive.name in ("pjit", "jit") for eqn in jaxpr.eqns)
    assert len(traces) == before + 2
    # A grad, vmap or jvp called outside jit evaluates as it goes: the call is the compiled program,
    # transformed whole, so the function is not traced again for a signature it has seen.
    before = len(traces)
    grad = jax.grad(lambda s: f(x, s).sum())
    assert float(grad(jnp.float64(0.5))) == pytest.approx(float(np.sum(np.asarray(x) ** 2)))
    assert float(grad(jnp.float64(0.8))) == pytest.approx(float(np.sum(np.asarray(x) ** 2)))
    np.testing.assert_allclose(jax.vmap(lambda s: f(x, s))(jnp.array([1.0, 2.0])), [x**2, 2 * x**2])
    tangent = jax.jvp(lambda s: f(x, s), (jnp.float64(0.5),), (jnp.float64(1.0),))[1]
    np.testing.assert_allclose(tangent, np.asarray(x) ** 2)
    assert len(traces) == before
    # Operation by operation on request (print, pdb): traced again at every call, the same numbers.
    before = len(traces)
    with operation_by_operation():
        np.testing.assert_allclose(f(x, 0.5), 0.5 * np.asarray(x) ** 2)
        f(x, 0.5)
    assert len(traces) == before + 2
    f(x, 0.5)
    assert len(traces) == before + 2  # compiled again after the block: the stored program


def test_library_functions_compile_once_and_give_the_map_s_orbit():
    theta, e, amplitude = 43 * DEG, 0.5, 7.45 * DEG
    orbit = wj.rotational_orbit(2, 1, theta, e, amplitude)
    assert wj.rotational_orbit.jitted._cache_size() >= 1
    before = wj.rotational_orbit.jitted._cache_size()
    again = wj.rotational_orbit(2, 1, np.float64(theta), np.float64(e), np.float64(amplitude))
    assert wj.rotational_orbit.jitted._cache_size() == before  # the same program
    np.testing.assert_array_equal(np.asarray(again.state.vector()), np.asarray(orbit.state.vector()))
    # The compiled call's orbit is a fixed point of the two-impact map (run operation by operation).
    nxt, _ = iterate.uncompiled(orbit.state, orbit.params, 2)
    x, y = np.array(orbit.state.vector()), np.array(nxt.vector())
    y[3] = x[3] + np.angle(np.exp(1j * (y[3] - x[3])))
    np.testing.assert_allclose(y, x, rtol=1e-10, atol=1e-10)
    # The same numbers as the function run operation by operation, to rounding.
    plain = wj.orbit_stability.uncompiled(wj.rotational_orbit.uncompiled(2, 1, theta, e, amplitude))
    fast = wj.orbit_stability(orbit)
    assert int(fast.stability) == int(plain.stability)
    np.testing.assert_allclose(np.sort_complex(np.asarray(fast.multipliers)),
                               np.sort_complex(np.asarray(plain.multipliers)), rtol=1e-11, atol=1e-12)


def test_grad_of_a_direct_call_equals_finite_differences():
    def vn(a):
        return wj.rotational_orbit(2, 1, 43 * DEG, 0.5, a).state.vn

    a, h = 7.45 * DEG, 1e-6
    fd = (float(vn(a + h)) - float(vn(a - h))) / (2 * h)
    # The grad of the compiled program (test above: no new trace), at two amplitudes.
    assert float(jax.grad(vn)(a)) == pytest.approx(fd, rel=1e-6)
    b = 7.6 * DEG
    fd_b = (float(vn(b + h)) - float(vn(b - h))) / (2 * h)
    compiled_b = float(jax.grad(vn)(b))
    assert compiled_b == pytest.approx(fd_b, rel=1e-6)
    # Traced into a caller's jit instead (the function as it is): the same derivative to rounding.
    assert float(jax.jit(jax.grad(vn))(b)) == pytest.approx(compiled_b, rel=1e-12)


def test_arguments_jit_cannot_take_run_operation_by_operation():
    # n and m as concrete arrays (allowed with period_one): not static values, so the call runs as it is.
    n, m = jnp.asarray(2), jnp.asarray(1)
    traced = wj.square_orbit(n, m, 0.8, 0.05, period_one=False)
    static = wj.square_orbit(2, 1, 0.8, 0.05)
    np.testing.assert_allclose(np.asarray(traced.state.vector()), np.asarray(static.state.vector()), rtol=1e-14)

    # A user's map: its step function is part of the model's structure, and the model compiles with it.
    def henon(x, p):
        return jnp.stack([1.0 - p["a"] * x[0] ** 2 + x[1], p["b"] * x[0]]), jnp.int32(0)

    model = UserMap(henon, 2, {"a": jnp.float64(1.4), "b": jnp.float64(0.3)})
    orbit = fixed_point(model, jnp.asarray([0.6, 0.2]))
    x = np.asarray(orbit.state.vector())
    # The Henon fixed point in closed form: x = (-(1 - b) + sqrt((1 - b)^2 + 4a)) / (2a), y = b x.
    root = (-(0.7) + np.sqrt(0.49 + 5.6)) / 2.8
    np.testing.assert_allclose(x, [root, 0.3 * root], rtol=1e-12)


def test_float32_direct_calls_compile_in_float32():
    with jax.enable_x64(False):
        orbit = wj.rotational_orbit(1, 1, np.float32(30 * DEG), np.float32(0.5), np.float32(7.5 * DEG))
        assert orbit.state.vr.dtype == jnp.float32
    orbit64 = wj.rotational_orbit(1, 1, 30 * DEG, 0.5, 7.5 * DEG)
    assert orbit64.state.vr.dtype == jnp.float64
    np.testing.assert_allclose(np.asarray(orbit.state.vector(), float), np.asarray(orbit64.state.vector()),
                               rtol=1e-5, atol=1e-5)


def test_boundary_and_polynomial_functions_compile_once_and_give_the_boundary():
    from wedgejax import boundary as B
    from wedgejax.polynomial import spectral_radius_quartic

    point = B.make_point(jnp.float64(30 * DEG), jnp.float64(0.5), jnp.float64(0.0))
    value = B.locate("rotational", 1, 1, "neimark-sacker", "amplitude", jnp.float64(8.2 * DEG), point)
    programs = B.locate.jitted._cache_size()
    again = B.locate("rotational", 1, 1, "neimark-sacker", "amplitude", jnp.float64(8.1 * DEG), point)
    assert B.locate.jitted._cache_size() == programs  # another guess: the same program, the same root
    assert float(again) == pytest.approx(float(value), rel=1e-12)
    # The boundary's own test function vanishes there.
    assert abs(float(B.margin_at("rotational", 1, 1, "neimark-sacker", point.at("amplitude", value)))) < 1e-12
    # The largest root modulus against NumPy's roots.
    c = (-0.3, -1.2, 0.1, 0.2)
    radius = spectral_radius_quartic(*(jnp.float64(x) for x in c))
    assert spectral_radius_quartic.jitted._cache_size() >= 1
    assert float(radius) == pytest.approx(np.max(np.abs(np.roots([1.0, *c]))), rel=1e-13)
