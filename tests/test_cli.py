"""The command line: `wedgejax orbit` JSON and one-line errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from wedgejax import orbits as ob
from wedgejax.cli import UserError, main, parse_grid
from wedgejax.multipliers import orbit_stability

DEG = np.pi / 180


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_orbit_json_has_the_interface_keys_and_matches_the_library(capsys):
    code, out, err = run(capsys, "orbit", "--model", "rotational", "--n", "1", "--m", "1", "--theta", "30",
                         "--e", "0.5", "--amplitude", "7.5", "--json")
    assert code == 0 and err == ""
    report = json.loads(out)
    for key in ("exists", "stability", "spectral_radius", "multipliers", "state", "flight_times"):
        assert key in report
    assert report["exists"] is True and report["stability"] == "stable"
    lib = orbit_stability(ob.rotational_orbit(1, 1, 30 * DEG, 0.5, 7.5 * DEG))
    assert report["spectral_radius"] == pytest.approx(float(lib.spectral_radius), rel=1e-12)
    assert len(report["multipliers"]) == 4 and all(len(z) == 2 for z in report["multipliers"])
    radius = max(np.hypot(re, im) for re, im in report["multipliers"])
    assert radius == pytest.approx(report["spectral_radius"], rel=1e-9)
    # Flight time of the (1,1) orbit is half a drive period (38).
    assert report["flight_times"] == [pytest.approx(np.pi / (2 * np.pi))]
    assert report["minimum_amplitude_deg"] == pytest.approx(
        np.rad2deg(2 * np.tan(30 * DEG) / (3 * np.pi)), rel=1e-12)


def test_orbit_below_minimum_amplitude_is_a_result(capsys):
    code, out, _ = run(capsys, "orbit", "--theta", "30", "--e", "0.5", "--amplitude", "1", "--json")
    report = json.loads(out)
    assert code == 0
    assert report["exists"] is False and report["stability"] == "none" and report["spectral_radius"] is None
    assert report["reason"] == "below_minimum_amplitude"


@pytest.mark.parametrize("argv, needle", [
    (["--theta", "95"], "theta = 95"),
    (["--theta", "0"], "theta = 0"),
    (["--e", "1.5"], "e = 1.5"),
    (["--e", "-0.1"], "e = -0.1"),
    (["--amplitude", "-2"], "amplitude = -2"),
    (["--n", "1", "--m", "2"], "m = 2 > n = 1"),
    (["--n", "0"], "n = 0"),
    (["--model", "pendulum"], "unknown model 'pendulum'"),
    (["--theta", "abc"], "'abc'"),
])
def test_bad_input_gives_one_clear_line(capsys, argv, needle):
    code, out, err = run(capsys, "orbit", *argv)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err


def test_parse_grid():
    np.testing.assert_array_equal(parse_grid("1:89:5", "theta"), np.linspace(1, 89, 5))
    np.testing.assert_array_equal(parse_grid("0.5", "e"), [0.5])
    for bad in ("1:2:0", "1:1:3", "1:2", "x:2:3", "1:2:2.5"):
        with pytest.raises(UserError):
            parse_grid(bad, "theta")


def test_installed_entry_point_runs():
    """`python -m wedgejax.cli` works as a program (what the console script calls)."""
    proc = subprocess.run([sys.executable, "-m", "wedgejax.cli", "orbit", "--model", "square", "--n", "2", "--m", "1",
                           "--e", "0.8", "--amplitude", "0.6", "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["period"] == 2 and report["exists"] is True
