"""The command line: `wedgejax orbit` JSON and one-line errors."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from wedgejax import orbits as ob
from wedgejax.cli import UserError, main, parse_grid
from wedgejax.multipliers import orbit_stability

DEG = np.pi / 180
# In-process calls must not fill the user's compilation cache (tests/conftest.py may set this for all).
os.environ.setdefault("WEDGEJAX_NO_CACHE", "1")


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


# ----------------------------------------------------------------------------------------
# The package wedgejax.cli: ranges, errors, laziness, the compilation cache.
# ----------------------------------------------------------------------------------------


def test_one_range_parser_for_every_form():
    from wedgejax.cli import grid_count, parse_interval, parse_number

    assert parse_interval("0.1:45", "range") == (0.1, 45.0)
    assert parse_number("-0.5", "e") == -0.5
    assert grid_count("1:89:400") == 400 and grid_count("30") == 1 and grid_count("1:2:x") == 1
    for bad, fn in [("9:3", parse_interval), ("5", parse_interval), ("1:2", parse_number), ("nan", parse_number),
                    ("inf:1:3", parse_grid), ("0:1:1e12", parse_grid)]:
        with pytest.raises(UserError):
            fn(bad, "x")


def test_text_output_prints_zero_not_minus_zero(capsys):
    """V_r of a period-one orbit is exactly 0 ((54)); the text output says 0, not -0."""
    code, out, _ = run(capsys, "orbit")
    assert code == 0 and "V_r = 0 m/s" in out and "-0 " not in out
    assert "theta = 30 deg, e = 0.5, amplitude = 10 deg" in out  # the defaults, named


@pytest.mark.parametrize("error, code, needle", [
    (NotADirectoryError(20, "Not a directory", "atlas.npz.partial"), 2, "atlas.npz.partial: Not a directory"),
    (PermissionError(13, "Permission denied", "/root/x"), 2, "Permission denied"),
    (MemoryError(), 2, "not enough memory"),
    (RuntimeError("RESOURCE_EXHAUSTED: Out of memory allocating 800000000000 bytes"), 2, "not enough memory"),
    (ZeroDivisionError("a bug"), 1, "internal error: ZeroDivisionError: a bug"),
])
def test_any_failure_is_one_line(monkeypatch, capsys, error, code, needle):
    import wedgejax.cli.orbit

    def fail(*args, **kwargs):
        raise error

    monkeypatch.setattr(wedgejax.cli.orbit, "orbit_report", fail)
    assert main(["orbit"]) == code
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_simulate_says_how_much_memory_a_huge_run_needs(capsys):
    code, out, err = run(capsys, "simulate", "--impacts", "100000000000")
    assert code == 2 and out == "" and err.count("\n") == 1 and " GB of memory" in err and "--impacts" in err


def test_animate_refuses_mp4_without_ffmpeg_before_computing(monkeypatch, tmp_path, capsys):
    from matplotlib import animation

    import wedgejax.animate

    def never(*args, **kwargs):
        raise AssertionError("computed frames before checking the writer")

    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    monkeypatch.setattr(wedgejax.animate, "juggling_frames", never)
    code, out, err = run(capsys, "animate", "--amplitude", "7.5", "--out", str(tmp_path / "a.mp4"))
    assert code == 2 and "ffmpeg" in err and err.count("\n") == 1 and not (tmp_path / "a.mp4").exists()


def test_usage_errors_are_one_line(capsys):
    for argv in (["orbit", "--n", "x"], ["orbit", "--bogus"], ["nosuchverb"], ["calibrate"]):
        code, out, err = run(capsys, *argv)
        assert code == 2 and out == "" and err.count("\n") == 1 and "error" in err, (argv, err)
    assert run(capsys, "--version")[0] == 0


LAZY = """
import importlib.util, sys, types
spec = importlib.util.find_spec("wedgejax")
# The package's own __init__ is not the command line's: load wedgejax.cli without it.
stub = types.ModuleType("wedgejax"); stub.__path__ = list(spec.submodule_search_locations); stub.__version__ = "0"
sys.modules["wedgejax"] = stub
import wedgejax.cli.app as app
# The verbs of this package (the other verb modules are checked by their owners).
app.VERB_MODULES = [m for m in app.VERB_MODULES if m.startswith("wedgejax.cli.")]
for argv in (["--help"], ["orbit", "--help"], ["--version"], ["boundary", "--help"], ["simulate", "--help"]):
    assert app.main(argv) == 0
print(sorted(m for m in sys.modules if m == "jax" or m.startswith("jax.") or m == "matplotlib"))
"""


def test_help_and_version_import_no_jax():
    """`wedgejax --help`, `VERB --help` and `--version` do not pay for importing JAX (issue 10)."""
    proc = subprocess.run([sys.executable, "-c", LAZY], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]"


def test_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    from wedgejax.cli.cache import cache_dir

    monkeypatch.delenv("WEDGEJAX_NO_CACHE", raising=False)
    monkeypatch.setenv("WEDGEJAX_CACHE_DIR", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c"
    monkeypatch.delenv("WEDGEJAX_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    if sys.platform != "darwin":
        assert cache_dir() == tmp_path / "xdg" / "wedgejax"
    monkeypatch.setenv("WEDGEJAX_NO_CACHE", "1")
    assert cache_dir() is None


def test_second_call_loads_the_compiled_programs_from_the_cache(tmp_path):
    """The first call fills the cache folder; the second gives the same answer from it."""
    env = {k: v for k, v in os.environ.items() if k != "WEDGEJAX_NO_CACHE"}
    env["WEDGEJAX_CACHE_DIR"] = str(tmp_path / "cache")
    argv = [sys.executable, "-m", "wedgejax.cli", "orbit", "--amplitude", "7.5", "--json"]
    first = subprocess.run(argv, capture_output=True, text=True, timeout=300, env=env)
    assert first.returncode == 0, first.stderr
    entries = sorted(p.name for p in (tmp_path / "cache" / "jax").iterdir())
    assert entries
    second = subprocess.run(argv, capture_output=True, text=True, timeout=300, env=env)
    assert second.returncode == 0 and second.stdout == first.stdout
    assert sorted(p.name for p in (tmp_path / "cache" / "jax").iterdir()) == entries  # nothing compiled anew
    off = subprocess.run(argv, capture_output=True, text=True, timeout=300,
                         env={**env, "WEDGEJAX_NO_CACHE": "1", "WEDGEJAX_CACHE_DIR": str(tmp_path / "off")})
    assert off.returncode == 0 and off.stdout == first.stdout and not (tmp_path / "off").exists()


def test_a_file_in_the_way_of_the_partial_folder_is_one_line(tmp_path, capsys):
    (tmp_path / "a.npz.partial").write_text("not a folder")
    code, out, err = run(capsys, "sweep", "--theta", "20:40:2", "--amplitude", "5:10:2", "--out",
                         str(tmp_path / "a.npz"), "--quiet")
    assert code == 2 and err.count("\n") == 1 and "a.npz.partial" in err and "Traceback" not in err
    assert not (tmp_path / "a.npz").exists()


def test_program_store_gives_the_kernels_answer_and_loads_it_without_tracing(tmp_path):
    """A stored (exported) program returns what the jitted function does; a second store on the
    same folder (a second process) runs it without calling the Python function again."""
    import jax
    import jax.numpy as jnp

    from wedgejax.cli.cache import ProgramStore
    from wedgejax.boundary import Point, path_frame, scan_points

    traced = []

    def kernel(k, x, y):
        traced.append(k)  # Python runs only while tracing
        return {"s": jnp.sin(k * x) + y, "n": jnp.sum(x > 0)}

    x, y = np.linspace(-1.0, 1.0, 7), np.float64(0.25)
    first = ProgramStore(tmp_path).call(kernel, (3,), (x, y))
    assert len(traced) == 1 and len(list(tmp_path.glob("*.jaxexport"))) == 1
    np.testing.assert_allclose(first["s"], np.sin(3 * x) + y, rtol=0, atol=1e-15)
    assert int(first["n"]) == 3
    second = ProgramStore(tmp_path).call(kernel, (3,), (x, y))
    assert len(traced) == 1  # loaded, not traced
    np.testing.assert_array_equal(second["s"], first["s"])
    ProgramStore(tmp_path).call(kernel, (2,), (x, y))  # another static argument: another program
    assert len(traced) == 2 and len(list(tmp_path.glob("*.jaxexport"))) == 2

    # The boundary kernel through the store equals the jitted kernel, bit for bit.
    fixed = Point(np.float64(0.0), np.float64(0.5), np.float64(0.1), np.float64(2.0), np.float64(9.81))
    frame = path_frame("theta", fixed)
    u = np.stack([np.linspace(0.2, 1.2, 9), np.zeros(9)], axis=-1)
    direct = scan_points("rotational", 1, 1, frame, u)
    stored = ProgramStore(tmp_path).call(scan_points, ("rotational", 1, 1), (frame, u))
    for a, b in zip(jax.tree_util.tree_leaves(direct), jax.tree_util.tree_leaves(stored)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_staged_block_kernel_runs_its_second_program_only_where_a_block_is_flagged(tmp_path):
    """A kernel with ``stages`` (wedgejax.kernels.Stages) in block mode, traced and through the program
    store: the kernel's own results; ``finish`` runs on the flagged blocks only and is stored by its own name."""
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from wedgejax.cli.cache import ProgramStore
    from wedgejax.kernels import Stages
    from wedgejax.sweep.engine import map_blocks

    def first(theta_row, e, amplitude_row, omega):
        x = theta_row[:, None] * amplitude_row[None, :] + e * omega
        return {"x": x, "flagged": x > 30.0, "finished": jnp.zeros(x.shape, bool)}

    def finish(theta_row, e, amplitude_row, omega, out):  # "finished" marks the blocks it ran on
        return {"x": jnp.where(out["flagged"], -out["x"], out["x"]), "flagged": out["flagged"],
                "finished": jnp.ones(out["x"].shape, bool)}

    @jax.jit
    def kernel(*args):
        return finish(*args, first(*args))

    blocks = []
    kernel.stages = Stages(jax.jit(first), lambda *a: blocks.append(1) or finish(*a), "flagged")
    theta, e, amplitude = np.linspace(0.0, 9.0, 10), np.array([0.0, 0.5]), np.linspace(0.0, 3.0, 4)
    # x > 30 only at e = 0.5 (x = theta A + 10 there, at most 27 at e = 0): one block of two is flagged.
    want = [kernel(jnp.asarray(theta), ev, jnp.asarray(amplitude), 20.0) for ev in e]
    assert not np.any(want[0]["flagged"]) and np.any(want[1]["flagged"])
    for programs in (None, ProgramStore(tmp_path)):
        blocks.clear()
        out, run = map_blocks(kernel, theta, e, amplitude, (20.0,), progress=False, memory_check=False,
                              programs=programs, program_name=None if programs is None else ("toy",))
        for j in range(e.size):
            for k in ("x", "flagged"):
                np.testing.assert_array_equal(out[k][:, j, :], np.asarray(want[j][k]), err_msg=f"{k} e = {e[j]}")
        assert run["chunks"] == 2 and len(blocks) == 1  # finish traced once, for the flagged block
        assert not np.any(out["finished"][:, 0, :]) and np.all(out["finished"][:, 1, :])  # and run there only
    assert len(list(tmp_path.glob("jitted-*.jaxexport"))) == 2  # first and finish, each under its name


def test_sweep_through_the_program_store_equals_the_traced_sweep(tmp_path):
    """Block mode with its kernel loaded from the store: the atlas of the traced kernel, bit for bit,
    and a second store (a second process) builds it without tracing the kernel again."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from wedgejax.cli.cache import ProgramStore
    from wedgejax.sweep import sweep

    theta, amplitude = np.deg2rad(np.linspace(5.0, 70.0, 7)), np.deg2rad(np.linspace(0.5, 20.0, 9))
    direct = sweep("rotational", 1, 1, theta, 0.5, amplitude, state=False, progress=False)
    first = sweep("rotational", 1, 1, theta, 0.5, amplitude, state=False, progress=False,
                  programs=ProgramStore(tmp_path))
    assert first.run["mode"] == "blocks" and len(list(tmp_path.glob("jitted-*.jaxexport"))) == 1
    exported = jax.export.export

    def refuse(*a, **k):
        raise AssertionError("the stored kernel was exported (traced) again")

    jax.export.export = refuse
    try:
        second = sweep("rotational", 1, 1, theta, 0.5, amplitude, state=False, progress=False,
                       programs=ProgramStore(tmp_path))
    finally:
        jax.export.export = exported
    for atlas in (first, second):
        for name in ("exists", "reason", "stability", "spectral_radius"):
            np.testing.assert_array_equal(np.asarray(getattr(atlas, name)), np.asarray(getattr(direct, name)),
                                          err_msg=name)
