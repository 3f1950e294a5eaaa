"""Atlases: agreement with single-orbit calls and with eigenvalues, chunking, files, resume, CLI."""

import io
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import wedgejax.sweep as sw
from wedgejax.cli import main
from wedgejax.family import analyse, orbit_of
from wedgejax.multipliers import Stability, jacobian
from wedgejax.sweep import Atlas, SweepError, load_atlas, save_atlas, sweep

DEG = np.pi / 180
# A small rotational (1, 1) grid: 12 x 3 x 10 = 360 points, six chunks of 64 (the last one padded). One
# chunk size throughout keeps the number of compilations small.
THETA = np.linspace(5.0, 60.0, 12) * DEG
E = np.array([0.0, 0.5, 0.9])
AMPLITUDE = np.linspace(0.5, 40.0, 10) * DEG
CHUNK = 64
FIELDS = ("exists", "reason", "stability", "spectral_radius", "state", "flight_times", "multipliers")


def same_bits(a, b) -> bool:
    """True when two arrays are identical bit for bit (NaNs included)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.fixture(scope="module")
def atlas():
    return sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK, multipliers=True, progress=False)


@pytest.fixture(scope="module")
def plain():
    """The default fields (state kept for a small grid, no multipliers), in chunks."""
    return sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK, progress=False)


def test_shapes_and_coordinates(atlas):
    shape = (THETA.size, E.size, AMPLITUDE.size)
    assert isinstance(atlas, Atlas) and atlas.shape == shape
    for name in ("exists", "reason", "stability", "spectral_radius"):
        assert getattr(atlas, name).shape == shape
    assert atlas.state.shape == shape + (4,)
    assert atlas.flight_times.shape == shape + (1,)  # period one
    assert atlas.multipliers.shape == shape + (4,) and np.iscomplexobj(atlas.multipliers)
    np.testing.assert_array_equal(atlas.theta, THETA)
    assert atlas.exists.dtype == bool
    # The grid holds stable, unstable and missing orbits, so the comparisons below mean something.
    assert atlas.stable.any() and (atlas.stability == Stability.UNSTABLE).any() and (~atlas.exists).any()
    assert atlas.metadata["model"] == "rotational" and atlas.metadata["n"] == 1 and atlas.metadata["period"] == 1


def test_singleton_axes_are_kept(plain):
    one = sweep("rotational", 1, 1, 30 * DEG, 0.5, AMPLITUDE, chunk_size=CHUNK, progress=False)
    assert one.shape == (1, 1, AMPLITUDE.size) and one.state.shape == (1, 1, AMPLITUDE.size, 4)
    assert one.multipliers is None
    two = sweep("rotational", 1, 1, [30 * DEG], E, 10 * DEG, chunk_size=CHUNK, progress=False)
    assert two.shape == (1, E.size, 1)


def test_atlas_agrees_point_by_point_with_single_orbit_calls(atlas):
    single = jax.jit(lambda t, e, a: analyse("rotational", 1, 1, t, e, a))
    for i, t in enumerate(THETA):
        for j, e in enumerate(E):
            for k, a in enumerate(AMPLITUDE):
                r = single(t, e, a)
                assert bool(atlas.exists[i, j, k]) == bool(r.exists)
                assert int(atlas.reason[i, j, k]) == int(r.reason)
                assert int(atlas.stability[i, j, k]) == int(r.stability)
                np.testing.assert_allclose(atlas.spectral_radius[i, j, k], r.spectral_radius, rtol=1e-12)
                np.testing.assert_allclose(atlas.state[i, j, k], r.state.vector(), rtol=1e-12, atol=1e-14)
                np.testing.assert_allclose(atlas.flight_times[i, j, k], r.flight_times, rtol=1e-12)
                np.testing.assert_allclose(np.sort_complex(atlas.multipliers[i, j, k]),
                                           np.sort_complex(np.asarray(r.multipliers)), rtol=1e-10, atol=1e-12)


def _eigen_radius(model, n, m, atlas_):
    """Spectral radius from numpy.linalg.eigvals of the core Jacobian at every grid point."""
    t, e, a = (x.ravel() for x in np.meshgrid(atlas_.theta, atlas_.e, atlas_.amplitude, indexing="ij"))
    jac = jax.jit(jax.vmap(lambda t, e, a: jacobian(orbit_of(model, n, m, t, e, a))))(t, e, a)
    jac = np.asarray(jac)
    finite = np.all(np.isfinite(jac), axis=(1, 2))
    radius = np.full(t.size, np.nan)
    radius[finite] = np.max(np.abs(np.linalg.eigvals(jac[finite])), axis=-1)
    return radius.reshape(atlas_.shape)


# The square wedge's (2, 1) multipliers are all double (its characteristic polynomial is the square
# of the bouncing ball's, see test_multipliers): any method, eigvals included, resolves a double
# root only to about sqrt(eps), so the comparison there is looser.
@pytest.mark.parametrize("model, n, m, theta, e, amplitude, rtol, margin", [
    ("rotational", 1, 1, np.linspace(5, 60, 24) * DEG, [0.0, 0.3, 0.7], np.linspace(0.2, 45, 24) * DEG, 1e-9, 1e-9),
    ("linear", 1, 1, np.linspace(10, 80, 16) * DEG, [0.2, 0.8], np.linspace(0.005, 0.3, 20), 1e-9, 1e-9),
    ("square", 2, 1, [45 * DEG], np.linspace(0.0, 1.0, 12), np.linspace(0.01, 0.5, 30), 1e-5, 1e-5),
])
def test_jury_verdict_equals_eigenvalue_verdict(model, n, m, theta, e, amplitude, rtol, margin):
    a = sweep(model, n, m, theta, e, amplitude, chunk_size=CHUNK, state=False, progress=False)
    radius = _eigen_radius(model, n, m, a)
    # Non-existent orbits are never stable, have class NONE and no spectral radius.
    assert np.all(a.stability[~a.exists] == Stability.NONE)
    assert np.all(np.isnan(a.spectral_radius[~a.exists]))
    assert not np.any(a.stable & ~a.exists)
    ok = a.exists
    assert ok.sum() > 20
    away = ok & (np.abs(radius - 1.0) > margin)
    np.testing.assert_array_equal(a.stable[away], radius[away] < 1.0)
    assert np.all(a.stability[away & (radius > 1.0)] == Stability.UNSTABLE)
    np.testing.assert_allclose(a.spectral_radius[ok], radius[ok], rtol=rtol)
    assert a.stable.any() and (a.stability == Stability.UNSTABLE).any()


def test_chunked_and_unchunked_runs_agree_bit_for_bit(plain):
    whole = sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=10**6, progress=False)
    assert whole.run["chunks"] == 1 and plain.run["chunks"] == 6
    for name in FIELDS[:-1]:
        assert same_bits(getattr(whole, name), getattr(plain, name)), name


def test_save_load_round_trip(atlas, tmp_path):
    path = tmp_path / "atlas.npz"
    save_atlas(path, atlas)
    assert sorted(os.listdir(tmp_path)) == ["atlas.npz"]  # no temporary file left behind
    with np.load(path, allow_pickle=False) as z:
        np.testing.assert_allclose(z["theta_deg"], np.linspace(5.0, 60.0, 12), rtol=1e-14)
        np.testing.assert_allclose(z["amplitude_deg"], np.linspace(0.5, 40.0, 10), rtol=1e-14)
        np.testing.assert_array_equal(z["e"], E)
        np.testing.assert_array_equal(z["stable"], (z["stability"] == Stability.STABLE) & z["exists"])
        assert z["stable"].dtype == bool and z["exists"].shape == atlas.shape
        assert list(z["stability_labels"]) == ["stable", "marginal", "unstable", "none", "undecided"]
        meta = json.loads(z["metadata"].item())  # a 0-d string (issue 12)
        assert meta["model"] == "rotational" and meta["n"] == 1 and meta["m"] == 1
        assert meta["omega"] == pytest.approx(2 * np.pi) and meta["g"] == pytest.approx(9.81)
        assert meta["units"]["amplitude"] == "rad" and "wedgejax_version" in meta
    back = load_atlas(path)
    for name in FIELDS:
        assert same_bits(getattr(back, name), getattr(atlas, name)), name
    assert back.metadata == json.loads(json.dumps(atlas.metadata))


def test_linear_atlas_file_names_amplitude_in_metres(tmp_path):
    a = sweep("linear", 1, 1, 30 * DEG, 0.5, [0.01, 0.02], chunk_size=CHUNK, state=False, progress=False)
    save_atlas(tmp_path / "lin.npz", a)
    with np.load(tmp_path / "lin.npz", allow_pickle=False) as z:
        np.testing.assert_array_equal(z["amplitude_m"], [0.01, 0.02])
        assert "amplitude_deg" not in z.files and "state" not in z.files


class Interrupt(Exception):
    pass


def test_resumed_sweep_equals_uninterrupted_and_recomputes_nothing(plain, tmp_path):
    out = tmp_path / "atlas.npz"
    calls = []

    def stop_after_two(done, total):
        calls.append((done, total))
        if len(calls) == 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK, progress=stop_after_two, out=out)
    assert not out.exists()
    chunks = sorted((tmp_path / "atlas.npz.partial").glob("*/chunk_*.npz"))
    assert [c.name for c in chunks] == ["chunk_0000000.npz", "chunk_0000001.npz"]
    # Mark a stored chunk: if the resumed sweep recomputed it the mark would vanish.
    with np.load(chunks[0], allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    marked = int(np.flatnonzero(data["exists"])[0])
    data["spectral_radius"][marked] = -7.0
    np.savez(chunks[0], **data)

    progress = []
    resumed = sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK,
                    progress=lambda d, t: progress.append(d), out=out)
    assert resumed.run["chunks_loaded"] == 2 and resumed.run["chunks_computed"] == 4
    assert progress[-1] == THETA.size * E.size * AMPLITUDE.size and progress == sorted(progress)
    assert resumed.spectral_radius.reshape(-1)[marked] == -7.0
    expected = np.array(plain.spectral_radius).reshape(-1)
    expected[marked] = -7.0
    assert same_bits(resumed.spectral_radius.reshape(-1), expected)
    for name in ("exists", "reason", "stability", "state", "flight_times"):
        assert same_bits(getattr(resumed, name), getattr(plain, name)), name
    # The completed file replaces the chunks; a third run loads it and computes nothing.
    assert out.exists() and not (tmp_path / "atlas.npz.partial").exists()
    again = sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK, progress=False, out=out)
    assert again.run["chunks_computed"] == 0 and same_bits(again.spectral_radius, resumed.spectral_radius)
    # Other arguments are another sweep: recomputed, and the old file (a wedgejax sweep) replaced.
    other = sweep("rotational", 1, 1, THETA, E[:1], AMPLITUDE, chunk_size=CHUNK, progress=False, out=out)
    assert other.run["chunks_computed"] == other.run["chunks"] and load_atlas(out).shape == (12, 1, 10)


@pytest.mark.parametrize("content", [b"precious data\n", None])
def test_existing_file_that_is_not_a_sweep_is_never_overwritten(tmp_path, content):
    out = tmp_path / "mine.npz"
    if content is None:
        np.savez(out, x=np.arange(3))
    else:
        out.write_bytes(content)
    before = out.read_bytes()
    with pytest.raises(SweepError, match="not a wedgejax sweep"):
        sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK, progress=False, out=out)
    assert out.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["mine.npz"]


@pytest.mark.parametrize("kwargs, match", [
    (dict(theta=np.pi / 2), "outside"),
    (dict(theta=[0.1, -0.1]), "outside"),
    (dict(e=1.2), "outside"),
    (dict(amplitude=-0.1), ">= 0"),
    (dict(amplitude=[]), "empty"),
    (dict(amplitude=np.ones((2, 2))), "1-D"),
    (dict(e=np.nan), "finite"),
    (dict(chunk_size=0), "chunk size"),
    (dict(model="nonsense"), "unknown model"),
    (dict(m=2), "m = 2 > n = 1"),
    (dict(omega=-1.0), "omega"),
])
def test_bad_arguments_raise_one_clear_error(kwargs, match):
    args = dict(model="rotational", n=1, m=1, theta=THETA, e=E, amplitude=AMPLITUDE)
    args.update(kwargs)
    extra = {k: args.pop(k) for k in ("chunk_size", "omega") if k in args}
    with pytest.raises(SweepError, match=match):
        sweep(args["model"], args["n"], args["m"], args["theta"], args["e"], args["amplitude"], progress=False, **extra)


def test_memory_plan(monkeypatch, tmp_path):
    monkeypatch.setattr(sw.store, "available_memory", lambda: 2000)  # bytes: 360 points need 11 each at least
    with pytest.raises(SweepError, match="even chunked"):
        sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK, state=False, progress=False,
              out=tmp_path / "a.npz")
    assert os.listdir(tmp_path) == []  # refused before anything was written
    with pytest.raises(SweepError, match="needs"):
        sw.map_grid(lambda x, y: {"s": x + y}, (np.arange(300.0), np.arange(3.0)), progress=False)
    # Results that fit (360 x 11 bytes), but not one chunk's working memory (tens of kB): refused too.
    monkeypatch.setattr(sw.store, "available_memory", lambda: 10_000)
    with pytest.raises(SweepError, match="smaller chunk size"):
        sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK, state=False, progress=False)
    monkeypatch.undo()
    monkeypatch.setattr(sw.family, "STATE_AUTO_LIMIT", 100)  # above it the fixed points are only kept on request
    a = sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK, progress=False)
    assert a.state is None and a.flight_times is None and a.exists.shape == (12, 3, 10)


def test_progress_bar():
    quiet = io.StringIO()  # not a terminal
    bar = sw._Progress(1000, None, stream=quiet)
    bar.update(500)
    bar.update(1000)
    bar.close()
    assert quiet.getvalue() == ""
    loud = io.StringIO()
    bar = sw._Progress(1000, True, stream=loud)
    bar.update(1000)
    bar.close()
    assert "100.0%" in loud.getvalue() and loud.getvalue().endswith("\n")
    off = io.StringIO()
    bar = sw._Progress(1000, False, stream=off)
    bar.update(1000)
    bar.close()
    assert off.getvalue() == ""


def test_map_grid_evaluates_any_point_function():
    def point(x, y, c):
        return {"sum": x + c * y, "pair": jnp.stack([x, y])}

    x, y = np.linspace(0, 1, 5), np.arange(7.0)
    res, run = sw.map_grid(point, (x, y), (10.0,), chunk_size=8, progress=False)
    np.testing.assert_array_equal(res["sum"], x[:, None] + 10.0 * y[None, :])
    assert res["pair"].shape == (5, 7, 2) and run["chunks"] == 1  # chunks are multiples of 64 points


# ----------------------------------------------------------------------------------------
# The command line.
# ----------------------------------------------------------------------------------------

CLI_GRID = ["--model", "rotational", "--n", "1", "--m", "1", "--theta", "5:60:12", "--e", "0:1:3",
            "--amplitude", "0.5:40:10"]


def test_cli_writes_an_atlas_numpy_can_read(plain, tmp_path, capsys):
    out = tmp_path / "atlas.npz"
    assert main(["sweep", *CLI_GRID, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "360 points" in text and "points/s" in text and "% are stable" in text
    with np.load(out, allow_pickle=False) as z:
        np.testing.assert_allclose(z["theta_deg"], np.linspace(5, 60, 12), rtol=1e-14)
        np.testing.assert_allclose(z["e"], [0.0, 0.5, 1.0])
        assert z["exists"].shape == (12, 3, 10)
        # The command line's e grid is 0, 0.5, 1: compare the shared values with the library sweep.
        np.testing.assert_array_equal(z["stability"][:, :2], plain.stability[:, :2])
    assert main(["sweep", *CLI_GRID, "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("args, fragment", [
    (["--theta", "10:10:5"], "empty range"),
    (["--amplitude", "1:5:0"], "COUNT = 0"),
    (["--theta", "95"], "outside (0, 90)"),
    (["--e", "-0.1"], "outside [0, 1]"),
    (["--amplitude", "1:x:3"], "expected a number"),
    (["--theta", "1:89:100000", "--e", "0:1:100000", "--amplitude", "1:5:1000"], "even chunked"),
    (["--out", "/nonexistent-dir/atlas.npz"], "does not exist"),
    (["--chunk-size", "0"], "--chunk-size"),
    (["--coordinator", "127.0.0.1:1"], "go together"),
    (["--theta=-1.7e308:1.7e308:3"], "span 1.7e308 - (-1.7e308) is not a finite number"),
    (["--amplitude=-1e308:1e308:2"], "is not a finite number"),
])
@pytest.mark.filterwarnings("error::RuntimeWarning")  # no NumPy overflow warning before the error line
def test_cli_bad_input_gets_one_error_line(args, fragment, capsys):
    base = ["--theta", "30", "--e", "0.5", "--amplitude", "10", "--quiet"]
    assert main(["sweep", *base, *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("wedgejax sweep: error:") and fragment in err[0], err


def test_cli_refuses_to_overwrite_a_foreign_file(tmp_path, capsys):
    out = tmp_path / "notes.npz"
    out.write_text("not an atlas")
    assert main(["sweep", "--theta", "30", "--e", "0.5", "--amplitude", "10", "--out", str(out)]) == 2
    assert "not a wedgejax sweep" in capsys.readouterr().err
    assert out.read_text() == "not an atlas"



def test_cli_without_out_says_nothing_was_written(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--theta", "30", "--e", "0.5", "--amplitude", "10"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("Swept 1 point (") and "Nothing was written" in text and "--out" in text
    assert os.listdir(tmp_path) == []
    assert main(["sweep", "--theta", "30", "--e", "0.5", "--amplitude", "10", "--quiet"]) == 2
    assert "--quiet without --out" in capsys.readouterr().err


def test_cli_partial_path_taken_by_a_file_is_one_error(tmp_path, capsys):
    out = tmp_path / "atlas.npz"
    (tmp_path / "atlas.npz.partial").write_text("x")
    assert main(["sweep", "--theta", "30", "--e", "0.5", "--amplitude", "10", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "atlas.npz.partial is a file" in err[0], err


def test_point_function_falls_back_to_analyse_without_the_fused_kernel(monkeypatch, plain):
    """With the fused kernel off the plain path is used; with it (where it covers the orbit) the same classes."""
    sw._point_function.cache_clear()
    monkeypatch.setattr(sw.family, "FUSED_KERNEL", False)
    assert sw.family._fused_kernel("rotational", 1, 1) is None
    without = sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK, state=False, progress=False)
    monkeypatch.undo()
    sw._point_function.cache_clear()
    fused = sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=CHUNK, state=False, progress=False)
    for a in (without, fused):  # both against the sweep that keeps the state (always the plain path)
        for name in ("exists", "reason", "stability"):
            np.testing.assert_array_equal(getattr(a, name), getattr(plain, name), err_msg=name)
        np.testing.assert_allclose(a.spectral_radius, plain.spectral_radius, rtol=1e-12)
    assert without.metadata["key"] != fused.metadata["key"] or sw.family._fused_kernel("rotational", 1, 1) is None


def test_without_the_radius_the_classes_are_the_same_and_the_radius_is_nan():
    """radius=False skips the characteristic polynomial's roots (the fused kernel's costliest part)."""
    th, am = np.linspace(20, 50, 7) * DEG, np.linspace(5, 30, 9) * DEG
    full = sweep("rotational", 1, 1, th, 0.5, am, progress=False, state=False)
    bare = sweep("rotational", 1, 1, th, 0.5, am, progress=False, state=False, radius=False)
    np.testing.assert_array_equal(bare.stability, full.stability)
    np.testing.assert_array_equal(bare.exists, full.exists)
    assert np.all(np.isnan(bare.spectral_radius)) and np.any(np.isfinite(full.spectral_radius))
