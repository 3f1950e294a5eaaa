"""Quartic roots and the spectral radius from them, against numpy.roots and roots put in by construction."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wedgejax.polynomial import polynomial_roots, spectral_radius_quartic


def _from_roots(roots: np.ndarray) -> np.ndarray:
    """Real monic quartics (highest power first) with the given roots (rows closed under conjugation)."""
    return np.array([np.real(np.poly(r)) for r in roots])


def _sets(rng, n=400):
    """Quartics of every root structure: random coefficients, two complex pairs, four real roots, a
    double real root, a double complex pair."""
    random = rng.normal(size=(n, 5))
    random[:, 0] = 1.0
    pair = rng.normal(size=(n, 2)) + 1j * rng.normal(size=(n, 2))
    real = rng.normal(size=(n, 4))
    double = rng.normal(size=(n, 4))
    double[:, 1] = double[:, 0]
    z = rng.normal(size=(n, 1)) + 1j * rng.normal(size=(n, 1))
    return {
        "random": (random, None),
        "two pairs": (_from_roots(np.concatenate([pair, pair.conj()], 1)), np.concatenate([pair, pair.conj()], 1)),
        "four real": (_from_roots(real), real),
        "double real": (_from_roots(double), double),
        "double pair": (_from_roots(np.concatenate([z, z, z.conj(), z.conj()], 1)),
                        np.concatenate([z, z, z.conj(), z.conj()], 1)),
    }


def _radius(poly):
    return spectral_radius_quartic(poly[..., 1], poly[..., 2], poly[..., 3], poly[..., 4])


@pytest.mark.parametrize("name", ["random", "two pairs", "four real", "double real", "double pair"])
def test_spectral_radius_quartic_matches_numpy_roots_and_the_full_roots(name):
    polys, roots = _sets(np.random.default_rng(7))[name]
    numpy_radius = np.array([np.max(np.abs(np.roots(p))) for p in polys])
    lean = np.asarray(jax.jit(_radius)(jnp.asarray(polys)))
    full = np.asarray(jnp.max(jnp.abs(jax.jit(polynomial_roots)(jnp.asarray(polys))), axis=-1))
    multiple = name.startswith("double")
    # A simple root is found to rounding; a double root only to about sqrt(eps) times its
    # conditioning, by every method (numpy.roots included).
    tol = 3e-5 if multiple else 1e-9
    np.testing.assert_allclose(lean, numpy_radius, rtol=tol)
    np.testing.assert_allclose(full, numpy_radius, rtol=tol)
    if roots is not None:  # against the roots put in, not another solver
        np.testing.assert_allclose(lean, np.max(np.abs(roots), axis=1), rtol=tol)
    np.testing.assert_allclose(lean, full, rtol=1e-5 if multiple else 1e-12)


def test_a_double_real_root_is_not_thrown_off_the_real_axis():
    """The cubic resolvent has a double root wherever the quartic does: its Newton polish must not
    take the step that f' (rounding noise there) asks for. Before the guard these quartics got four
    complex roots and a spectral radius up to 60 % off."""
    rng = np.random.default_rng(1)
    roots = rng.normal(size=(20000, 4))
    roots[:, 1] = roots[:, 0]
    polys = jnp.asarray(_from_roots(roots))
    found = np.asarray(jax.jit(polynomial_roots)(polys))
    np.testing.assert_allclose(np.max(np.abs(found), axis=1), np.max(np.abs(roots), axis=1), rtol=3e-5)
    assert np.max(np.abs(found.imag)) < 1e-4  # four real roots stay (nearly) real


def test_spectral_radius_quartic_traces_under_vmap_and_grad():
    """vmap gives the batched answer; grad equals the implicit-function derivative of the largest
    root, d|z|/dc_k = -Re(conj(z) z^(4-k) / p'(z)) / |z| (a simple real root here)."""
    poly = np.array([1.0, -0.3, -1.2, 0.1, 0.2])
    batched = jax.vmap(lambda c: _radius(c))(jnp.asarray(np.stack([poly, poly * [1, 1, 1, 1, 0.5]])))
    for row, p in zip(np.asarray(batched), (poly, poly * [1, 1, 1, 1, 0.5])):
        assert row == pytest.approx(np.max(np.abs(np.roots(p))), rel=1e-12)
    grad = np.asarray(jax.grad(lambda c: _radius(c))(jnp.asarray(poly)))
    z = max(np.roots(poly), key=abs)
    dp = np.polyval(np.polyder(poly), z)
    expected = [-np.real(np.conj(z) * z ** (4 - k) / dp) / abs(z) for k in range(1, 5)]
    np.testing.assert_allclose(grad[1:], expected, rtol=1e-8)


def test_spectral_radius_quartic_in_float32_is_right_to_float32():
    polys, _ = _sets(np.random.default_rng(3))["two pairs"]
    expected = np.array([np.max(np.abs(np.roots(p))) for p in polys])
    got = np.asarray(jax.jit(_radius)(jnp.asarray(polys, jnp.float32)))
    assert got.dtype == np.float32
    # Root conditioning: |dz| ~ eps |p|(|z|) / |p'(z)|, so a loose but dtype-scaled bound.
    np.testing.assert_allclose(got, expected, rtol=2e3 * np.finfo(np.float32).eps)


def test_a_double_pair_on_the_circle_is_marginal_whatever_the_rounding():
    """(lambda^2 - 2 cos(psi) lambda + 1)^2: z = 2 cos(psi) twice, disc = 0 exactly in exact arithmetic.

    Rounded, disc is +-1e-16: the verdict must not follow its sign. A pair split off the circle by
    a genuine amount (disc = -1e-6) stays unstable.
    """
    from wedgejax.polynomial import reciprocal_quartic_marginal

    psi = np.linspace(0.1, 3.0, 30)
    a = -4.0 * np.cos(psi)
    b = 2.0 + 4.0 * np.cos(psi) ** 2
    for db in (0.0, 4e-16, -4e-16, 1e-15):
        assert np.all(np.asarray(reciprocal_quartic_marginal(jnp.asarray(a), jnp.asarray(b + db))))
    assert not np.any(np.asarray(reciprocal_quartic_marginal(jnp.asarray(a), jnp.asarray(b + 2.5e-7))))
    # Outside |z| < 2 it is unstable, double or not.
    assert not np.any(np.asarray(reciprocal_quartic_marginal(jnp.asarray(np.full(3, -8.4)), jnp.full(3, 2 + 17.64))))
