"""Atlas files: atomic writes, the chunk store's writer thread, 0-d metadata, old files, labelled loading."""

import json
import os
import sys
import types

import numpy as np
import pytest

import wedgejax.sweep as sw
from wedgejax.multipliers import Stability
from wedgejax.sweep import SweepError, load, load_atlas, save_atlas, store, sweep

DEG = np.pi / 180
THETA = np.array([20.0, 40.0]) * DEG
E = np.array([0.3, 0.8])
AMPLITUDE = np.linspace(1.0, 30.0, 5) * DEG


@pytest.fixture(scope="module")
def atlas():
    return sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=64, progress=False)


# ----------------------------------------------------------------------------------------
# Atomic writes.
# ----------------------------------------------------------------------------------------


def test_atomic_write_replaces_whole_or_not_at_all(tmp_path):
    path = tmp_path / "f.bin"
    path.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with store.atomic_write(path) as f:
            f.write(b"half")
            raise RuntimeError("interrupted")
    assert path.read_bytes() == b"old" and os.listdir(tmp_path) == ["f.bin"]
    with store.atomic_write(path) as f:
        f.write(b"new")
    assert path.read_bytes() == b"new" and os.listdir(tmp_path) == ["f.bin"]
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's owner-only 0o600
    with store.atomic_write(tmp_path / "t.json", "w") as f:  # text too (JSON reports)
        json.dump({"a": 1}, f)
    assert json.loads((tmp_path / "t.json").read_text()) == {"a": 1}


# ----------------------------------------------------------------------------------------
# The file: 0-d metadata, round trip, files of format 1, labelled arrays.
# ----------------------------------------------------------------------------------------


def test_metadata_is_a_0d_string_json_reads(atlas, tmp_path):
    path = tmp_path / "a.npz"
    save_atlas(path, atlas)
    with np.load(path, allow_pickle=False) as z:
        assert z["metadata"].shape == () and z["run"].shape == ()
        meta = json.loads(z["metadata"].item())
        run = json.loads(z["run"].item())
        assert json.loads(str(z["metadata"])) == meta  # as simulate's files read
        # Compact: codes as int8, flags as bool, the radius in the precision it was computed in.
        assert z["stability"].dtype == np.int8 and z["reason"].dtype == np.int8 and z["exists"].dtype == bool
        assert z["spectral_radius"].dtype == atlas.spectral_radius.dtype
    assert meta["format"] == "wedgejax-sweep" and meta["format_version"] == 2 and meta["model"] == "rotational"
    assert run["points"] == atlas.exists.size


def test_round_trip_through_load_gives_labelled_arrays(atlas, tmp_path):
    path = tmp_path / "a.npz"
    save_atlas(path, atlas)
    f = load(path)
    assert f.dims == ("theta_deg", "e", "amplitude_deg")
    np.testing.assert_allclose(f["theta_deg"], [20.0, 40.0], rtol=1e-14)
    np.testing.assert_array_equal(f["e"], E)
    np.testing.assert_allclose(f.coords["amplitude_deg"], np.linspace(1.0, 30.0, 5), rtol=1e-14)
    for name in ("exists", "reason", "stability", "spectral_radius", "state", "flight_times"):
        np.testing.assert_array_equal(f[name], getattr(atlas, name), err_msg=name)
    np.testing.assert_array_equal(f["stable"], atlas.stability == Stability.STABLE)
    assert "multipliers" not in f.data and f.metadata == json.loads(json.dumps(atlas.metadata))
    assert f.metadata["units"]["amplitude_deg"] == "deg"


def test_linear_file_has_amplitude_in_metres(tmp_path):
    a = sweep("linear", 1, 1, 30 * DEG, 0.5, [0.01, 0.02], chunk_size=64, state=False, progress=False)
    save_atlas(tmp_path / "lin.npz", a)
    f = load(tmp_path / "lin.npz")
    assert f.dims == ("theta_deg", "e", "amplitude_m") and "state" not in f.data
    np.testing.assert_array_equal(f["amplitude_m"], [0.01, 0.02])


def test_a_file_of_format_1_still_loads(atlas, tmp_path):
    """Files written before 0-d metadata hold one-element string arrays: write one by hand."""
    path = tmp_path / "old.npz"
    meta = dict(atlas.metadata, format_version=1)
    np.savez_compressed(path, theta=atlas.theta, theta_deg=np.rad2deg(atlas.theta), e=atlas.e,
                        amplitude=atlas.amplitude, amplitude_deg=np.rad2deg(atlas.amplitude), exists=atlas.exists,
                        stable=atlas.stable, stability=atlas.stability, reason=atlas.reason,
                        spectral_radius=atlas.spectral_radius, metadata=np.asarray([json.dumps(meta)]),
                        run=np.asarray([json.dumps({"chunks": 1})]))
    back = load_atlas(path)
    assert back.metadata["format_version"] == 1 and back.run == {"chunks": 1} and back.state is None
    np.testing.assert_array_equal(back.stability, atlas.stability)
    f = load(path)
    np.testing.assert_array_equal(f["spectral_radius"], atlas.spectral_radius)
    assert f.dims == ("theta_deg", "e", "amplitude_deg")
    # A sweep with the same arguments recognises it as a sweep file (overwritable, not foreign).
    assert store.sweep_metadata(path)["model"] == "rotational"


def test_to_xarray_names_dims_and_coords(atlas, tmp_path, monkeypatch):
    save_atlas(tmp_path / "a.npz", atlas)
    f = load(tmp_path / "a.npz")
    # xarray is optional: without it, one clear ImportError.
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(ImportError, match="needs xarray"):
        f.to_xarray()
    # With it, a Dataset of (dims, values) variables on the file's coordinates.
    made = {}

    def dataset(variables, coords, attrs):
        made.update(variables=variables, coords=coords, attrs=attrs)
        return "dataset"

    monkeypatch.setitem(sys.modules, "xarray", types.SimpleNamespace(Dataset=dataset))
    assert f.to_xarray() == "dataset"
    dims, values = made["variables"]["spectral_radius"]
    assert dims == ("theta_deg", "e", "amplitude_deg") and values.shape == atlas.shape
    assert made["variables"]["state"][0] == dims + ("state_component",)
    assert made["coords"]["state_component"] == ["vr", "vn", "r", "phase"]
    assert json.loads(made["attrs"]["metadata"])["model"] == "rotational" and made["attrs"]["n"] == 1


# ----------------------------------------------------------------------------------------
# The chunk store.
# ----------------------------------------------------------------------------------------


def test_chunk_store_writer_thread_writes_everything_and_reports_errors(tmp_path, monkeypatch):
    cs = store.ChunkStore(tmp_path / "p" / "key", {"what": "test"})
    fields = {"x": ((3,), np.dtype(np.int8)), "r": ((3,), np.dtype(np.float32))}
    for c in range(6):
        cs.save(c, {"x": np.full(3, c, np.int8), "r": np.full(3, c / 2, np.float32)})
    cs.flush()
    for c in range(6):
        data = cs.load(c, fields)
        np.testing.assert_array_equal(data["x"], [c] * 3)
        assert data["r"].dtype == np.float32  # stored in the precision it came in
    assert cs.load(0, {"x": ((4,), np.dtype(np.int8))}) is None  # wrong shape: recomputed
    assert not any(p.name.endswith(".tmp") for p in cs.dir.iterdir())

    def broken(c, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cs, "write", broken)
    cs.save(7, {"x": np.zeros(3, np.int8)})
    with pytest.raises(OSError, match="No space"):
        cs.flush()
    monkeypatch.undo()
    cs.discard()
    assert not (tmp_path / "p").exists()


def test_a_file_where_the_partial_folder_goes_is_one_clear_error(tmp_path):
    out = tmp_path / "a.npz"
    (tmp_path / "a.npz.partial").write_text("in the way")
    with pytest.raises(SweepError, match=r"a\.npz\.partial is a file"):
        sweep("rotational", 1, 1, THETA, E, AMPLITUDE, chunk_size=64, progress=False, out=out)
    assert (tmp_path / "a.npz.partial").read_text() == "in the way" and not out.exists()


def test_interrupted_sweep_keeps_what_the_writer_had_queued(tmp_path):
    out = tmp_path / "a.npz"
    theta = np.linspace(10, 60, 8) * DEG  # 8 x 2 x 5 = 80 points: two chunks of 64

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep("rotational", 1, 1, theta, E, AMPLITUDE, chunk_size=64, progress=stop, out=out)
    assert [p.name for p in (tmp_path / "a.npz.partial").glob("*/chunk_*.npz")] == ["chunk_0000000.npz"]
    resumed = sweep("rotational", 1, 1, theta, E, AMPLITUDE, chunk_size=64, progress=False, out=out)
    assert resumed.run["chunks_loaded"] == 1 and resumed.run["chunks_computed"] == 1
    whole = sweep("rotational", 1, 1, theta, E, AMPLITUDE, chunk_size=64, progress=False)
    np.testing.assert_array_equal(resumed.spectral_radius, whole.spectral_radius)


def test_short_sweeps_write_no_chunks_long_ones_all(tmp_path, monkeypatch):
    theta = np.linspace(10, 60, 8) * DEG  # 80 points: two chunks of 64
    written = []
    write = store.ChunkStore.write
    monkeypatch.setattr(store.ChunkStore, "write", lambda self, c, data: (written.append(c), write(self, c, data)))
    a = sweep("rotational", 1, 1, theta, E, AMPLITUDE, chunk_size=64, progress=False, out=tmp_path / "a.npz")
    assert written == [] and a.run["chunks_computed"] == 2  # done within CHECKPOINT_SECONDS: the file alone
    monkeypatch.setattr(sw.family, "CHECKPOINT_SECONDS", 0.0)  # every chunk is kept as soon as it is done
    b = sweep("rotational", 1, 1, theta, E, AMPLITUDE, chunk_size=64, progress=False, out=tmp_path / "b.npz")
    assert sorted(written) == [0, 1] and sorted(os.listdir(tmp_path)) == ["a.npz", "b.npz"]
    np.testing.assert_array_equal(load_atlas(tmp_path / "a.npz").spectral_radius, b.spectral_radius)


# ----------------------------------------------------------------------------------------
# Memory, summary, progress bar text.
# ----------------------------------------------------------------------------------------


def test_check_memory(monkeypatch):
    monkeypatch.setattr(store, "available_memory", lambda: 1000)
    store.check_memory(10, 80)  # 800 bytes = the 0.8 allowed
    with pytest.raises(SweepError, match="even chunked"):
        store.check_memory(10, 81)
    with pytest.raises(SweepError, match="one chunk of 64 points"):
        store.check_memory(10, 11, working=700, chunk=64)


def test_summary_counts_the_real_points_with_plurals():
    one = sweep("rotational", 1, 1, 30 * DEG, 0.5, 10 * DEG, chunk_size=64, progress=False)
    text = sw.summary(one)
    assert text.startswith("Swept 1 point (1 x 1 x 1") and "of 1 chunk of 1 point in" in text, text
    assert "of 64 points" not in text and "on 1 device." in text


def test_progress_bar_text_is_the_figures_bar():
    for done, total in [(0, 4), (1, 4), (3, 7), (7, 7)]:
        filled = round(20 * done / total)
        assert sw.progress.bar(done, total) == "[" + "#" * filled + "-" * (20 - filled) + f"] {done}/{total}"
    assert sw.progress.bar(5, 10, 4, ends="||", empty=" ", count=False) == "|##  |"
