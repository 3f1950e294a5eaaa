"""Design and calibration through the stability computation (optax).

References: numpy's roots for the surrogate's bounds, an independent dense scan for the design's
optimum, synthetic observations made with a known e for the calibration.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import wedgejax
from wedgejax.boundary import evaluate, make_point, plane_frame
from wedgejax.optimise import calibrate, design, observe_intervals, spectral_surrogate
from wedgejax.orbits import rotational_minimum_amplitude

DEG = np.pi / 180.0


@pytest.mark.parametrize("p", [8.0, 128.0])
def test_surrogate_bounds_the_spectral_radius(p):
    rng = np.random.default_rng(1)
    for _ in range(5):
        roots = np.concatenate([rng.normal(size=2) * 0.6, [0.5 * np.exp(1j * rng.uniform(0, 3))]])
        roots = np.concatenate([roots, [np.conj(roots[-1])]])
        poly = np.real(np.poly(roots))
        s, rho = (float(v) for v in spectral_surrogate(jnp.asarray(poly), p))
        ref = np.max(np.abs(np.roots(poly)))
        assert rho == pytest.approx(ref, rel=1e-10)
        assert ref <= s * (1 + 1e-12) and s <= 4 ** (1 / p) * ref * (1 + 1e-12)


@pytest.fixture(scope="module")
def designed():
    return design("rotational", 1, 1, e=0.5, theta_range=(10 * DEG, 60 * DEG), amplitude_range=(1 * DEG, 40 * DEG),
                  coarse=(24, 24), steps=100)


def test_design_finds_the_least_spectral_radius(designed):
    """The optimum beats its start and a dense scan of the box (A logarithmic above the minimum)."""
    d = designed
    assert d.stability == "stable" and d.margin == pytest.approx(1.0 - d.spectral_radius)
    assert d.spectral_radius <= d.start[2]
    assert 10 * DEG <= d.theta <= 60 * DEG and 1 * DEG <= d.amplitude <= 40 * DEG
    # The reported radius is the core's, at the reported point.
    a = wedgejax.analyse("rotational", 1, 1, d.theta, 0.5, d.amplitude)
    assert float(a.spectral_radius) == pytest.approx(d.spectral_radius, rel=1e-12)
    thetas = np.linspace(10 * DEG, 60 * DEG, 126)
    rel = np.geomspace(1e-6, 3.0, 240)
    tt, rr = np.meshgrid(thetas, rel, indexing="ij")
    amps = np.asarray(rotational_minimum_amplitude(1, tt, 0.5)) * (1.0 + rr)
    keep = amps <= 40 * DEG
    frame = plane_frame("theta", "amplitude", (0.0, 0.0), (1.0, 1.0), make_point(e=0.5))
    exists, _, _, lam = evaluate("rotational", 1, 1, frame, np.stack([tt[keep], amps[keep]], -1))
    best = float(np.min(np.max(np.abs(lam[exists]), -1)))  # the core's multipliers (family.analyse)
    assert d.spectral_radius <= best + 2e-4


def test_design_raises_where_no_orbit_exists():
    with pytest.raises(ValueError):
        design("rotational", 1, 1, e=0.5, theta_range=(30 * DEG, 40 * DEG), amplitude_range=(0.1 * DEG, 0.5 * DEG),
               coarse=(4, 4), steps=2)


@pytest.fixture(scope="module")
def observations():
    """Synthetic observations of the stable intervals at three angles, made with e = 0.5."""
    obs = observe_intervals("rotational", 1, 1, np.array([30.0, 35.0, 40.0]) * DEG, 0.5,
                            amplitude_range=(1 * DEG, 30 * DEG))
    assert len(obs) == 3
    return obs


def test_calibration_recovers_e(observations):
    res = calibrate("rotational", 1, 1, observations, e0=0.4, amplitude_range=(1 * DEG, 30 * DEG))
    assert abs(res.e - 0.5) < 1e-4
    for (theta, low, high), (theta_p, low_p, high_p) in zip(observations, res.predicted):
        assert theta_p == theta
        assert low_p == pytest.approx(low, rel=1e-4) and high_p == pytest.approx(high, rel=1e-4)


def test_calibration_rejects_nonsense():
    with pytest.raises(ValueError):
        calibrate("rotational", 1, 1, [], amplitude_range=(1 * DEG, 30 * DEG))
    with pytest.raises(ValueError):
        calibrate("rotational", 1, 1, [(30 * DEG, 7 * DEG, 8 * DEG)], e0=1.5, amplitude_range=(1 * DEG, 30 * DEG))


def test_cli_design_and_calibrate(capsys, observations):
    import json

    from wedgejax.cli import main

    assert main(["design", "--e", "0.5", "--theta-range", "10:60", "--amplitude-range", "1:40", "--steps", "5",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["stability"] == "stable" and d["spectral_radius"] <= d["start"]["spectral_radius"]
    spec = ",".join(f"{np.rad2deg(t):.12g}:{np.rad2deg(lo):.12g}:{np.rad2deg(hi):.12g}" for t, lo, hi in observations)
    assert main(["calibrate", "--observations", spec, "--e0", "0.45", "--amplitude-range", "1:30", "--json"]) == 0
    c = json.loads(capsys.readouterr().out)
    assert abs(c["e"] - 0.5) < 1e-4 and len(c["fit"]) == 3
    assert main(["calibrate", "--observations", "30:9:8"]) == 2
    assert "0 < LOW < HIGH" in capsys.readouterr().err
    assert main(["design", "--e", "0.5", "--theta-range", "40:30"]) == 2
    assert "LO < HI" in capsys.readouterr().err


def test_docs_examples_run(capsys):
    """The Python blocks of docs/boundaries.md run as they stand; their asserts are its claims."""
    import pathlib
    import re

    text = (pathlib.Path(__file__).parent.parent / "docs" / "boundaries.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 5
    namespace = {}
    for block in blocks:
        exec(compile(block, "docs/boundaries.md", "exec"), namespace)
    out = capsys.readouterr().out
    assert "8.1696307489 deg  neimark-sacker  stable -> unstable" in out
    assert "resonance 1:4 [45." in out
