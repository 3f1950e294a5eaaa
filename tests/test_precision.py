"""float32 gives float32-accurate answers, or says it cannot decide; never a silent "no orbit".

Every check compares a float32 run with the float64 run of the same points (conftest switches
float64 on; ``jax.enable_x64(False)`` runs a block in float32). The stated tolerances: a float32
class that is decided equals float64's; a float32 existence verdict differs from float64's only
within a relative 1e-5 of an amplitude where float64's verdict itself changes.
"""

import subprocess
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import wedgejax as wj
from wedgejax import precision
from wedgejax.multipliers import Stability
from wedgejax.reasons import Reason

DEG = np.pi / 180
REL = 1e-5  # relative amplitude within which float32 may see the existence edge elsewhere

CASES = [("rotational", 1, 1, 0.5, (1.0 * DEG, 40.0 * DEG)), ("rotational", 1, 1, 0.0, (1.0 * DEG, 40.0 * DEG)),
         ("rotational", 2, 1, 0.5, (1.0 * DEG, 20.0 * DEG)), ("linear", 1, 1, 0.5, (0.01, 0.5))]


def _atlas(model, n, m):
    return jax.jit(jax.vmap(lambda t, e, a: (lambda r: (r.stability, r.exists, r.spectral_radius))(
        wj.analyse(model, n, m, t, e, a))))


@pytest.mark.parametrize("model,n,m,e,amplitudes", CASES)
def test_float32_atlas_equals_float64_where_it_decides(model, n, m, e, amplitudes):
    th, am = np.meshgrid(np.linspace(5, 60, 60) * DEG, np.linspace(*amplitudes, 60))
    th, am = th.ravel(), am.ravel()
    es = np.full_like(th, e)
    fn = _atlas(model, n, m)
    c64, x64, r64 = (np.asarray(v) for v in fn(th, es, am))
    with jax.enable_x64(False), warnings.catch_warnings():
        warnings.simplefilter("ignore", precision.PrecisionWarning)
        f32 = _atlas(model, n, m)
        out = f32(*(jnp.asarray(v, jnp.float32) for v in (th, es, am)))
        assert out[2].dtype == jnp.float32
        c32, x32, r32 = (np.asarray(v) for v in out)
    both = x64 & x32
    decided = both & (c32 != Stability.UNDECIDED)
    np.testing.assert_array_equal(c32[decided], c64[decided])
    assert np.mean(c32[both] == Stability.UNDECIDED) < 0.02  # the band is narrow
    np.testing.assert_allclose(r32[decided], r64[decided], rtol=2e-3)  # float32-accurate radius
    # Existence differs only next to a float64 existence edge.
    odd = np.flatnonzero(x64 != x32)
    if odd.size:
        lo, hi = (np.asarray(fn(th[odd], es[odd], am[odd] * (1 + s * REL))[1]) for s in (-1, 1))
        assert np.all(lo != hi), "float32 and float64 disagree on existence away from an edge"


def test_undecided_only_in_float32():
    # Exactly on a flip of the Henon map float64 still decides (as computed); float32 says so.
    from wedgejax.usermap import UserMap, fixed_point

    def henon(x, p):
        return jnp.stack([1.0 - p["a"] * x[0] ** 2 + x[1], p["b"] * x[0]]), jnp.int32(0)

    a = 3 * 0.7**2 / 4
    with jax.enable_x64(False), warnings.catch_warnings():
        warnings.simplefilter("ignore", precision.PrecisionWarning)
        model = UserMap(henon, 2, {"a": jnp.float32(a), "b": jnp.float32(0.3)})
        orbit = fixed_point(model, jnp.asarray([0.8, 0.25], jnp.float32))
        assert bool(orbit.exists)
        assert int(wj.orbit_stability(orbit).stability) == Stability.UNDECIDED
    model = UserMap(henon, 2, {"a": jnp.float64(a), "b": jnp.float64(0.3)})
    assert int(wj.orbit_stability(fixed_point(model, jnp.asarray([0.8, 0.25]))).stability) != Stability.UNDECIDED


def test_exact_model_says_float32_cannot_decide():
    with jax.enable_x64(False), warnings.catch_warnings():
        warnings.simplefilter("ignore", precision.PrecisionWarning)
        a = wj.analyse("exact", 1, 1, jnp.float32(30 * DEG), jnp.float32(0.5), jnp.float32(7.5 * DEG))
        assert int(a.reason) == Reason.INSUFFICIENT_PRECISION
        assert int(a.stability) == Stability.NONE


def test_readme_example_in_float32_warns_once_and_is_right():
    # A new user who forgets the x64 line: the README's numbers to float32 accuracy, and one warning.
    code = (
        "import warnings, numpy as np, wedgejax\n"
        "deg = np.pi / 180\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    a = wedgejax.analyse('rotational', 1, 1, theta=30 * deg, e=0.5, amplitude=7.5 * deg)\n"
        "    b = wedgejax.analyse('rotational', 2, 1, theta=43 * deg, e=0.5, amplitude=7.45 * deg)\n"
        "print(bool(a.exists), wedgejax.Stability(int(a.stability)).label, float(a.spectral_radius))\n"
        "print(bool(b.exists), wedgejax.Stability(int(b.stability)).label, float(b.spectral_radius))\n"
        "print(sum(issubclass(x.category, wedgejax.precision.PrecisionWarning) for x in w))\n"
    )
    env = {"JAX_ENABLE_X64": "0", "JAX_PLATFORMS": "cpu", "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n")
    first, second = lines[0].split(), lines[1].split()
    ref1 = wj.analyse("rotational", 1, 1, 30 * DEG, 0.5, 7.5 * DEG)
    ref2 = wj.analyse("rotational", 2, 1, 43 * DEG, 0.5, 7.45 * DEG)
    assert first[:2] == ["True", "stable"] and second[:2] == ["True", "stable"]
    assert abs(float(first[2]) - float(ref1.spectral_radius)) < 1e-5
    assert abs(float(second[2]) - float(ref2.spectral_radius)) < 1e-4
    assert lines[2] == "1"
