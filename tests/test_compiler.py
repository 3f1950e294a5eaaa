"""XLA's classic CPU emitters (wedgejax.cli.compiler): when the command line sets the flag; the classes do not change.

The suite itself runs with the flag where this jaxlib knows it (tests/conftest.py); the last test
computes atlases in the suite's process and the same atlases in a child process with XLA's default
emitters, and compares.
"""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from wedgejax.cli import compiler


@pytest.fixture
def clean_env(monkeypatch):
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.delenv(compiler.OFF, raising=False)
    monkeypatch.setattr(compiler, "_backend_started", lambda: False)  # as in a fresh `wedgejax` process
    return monkeypatch


def test_flag_is_added_once_asked_and_the_answer_is_kept_per_jaxlib(clean_env, tmp_path):
    supported = compiler.flag_supported()
    assert compiler.use_classic_emitters(tmp_path) is supported  # asked by a child process, and recorded
    assert os.environ.get("XLA_FLAGS") == (compiler.FLAG if supported else None)
    record = json.loads((tmp_path / compiler.RECORD).read_text())
    assert record == {compiler._jaxlib_version(): supported}
    # The next call reads the answer instead of asking.
    clean_env.delenv("XLA_FLAGS", raising=False)
    clean_env.setattr(compiler, "_start_probe", lambda environ=None: pytest.fail("asked again"))
    assert compiler.use_classic_emitters(tmp_path) is supported


def test_an_unknown_flag_is_never_set(clean_env, tmp_path):
    (tmp_path / compiler.RECORD).write_text(json.dumps({compiler._jaxlib_version(): False}))
    assert compiler.use_classic_emitters(tmp_path) is False
    assert "XLA_FLAGS" not in os.environ


def test_the_users_flags_the_off_switch_and_a_started_backend_win(clean_env, tmp_path):
    (tmp_path / compiler.RECORD).write_text(json.dumps({compiler._jaxlib_version(): True}))
    clean_env.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    assert compiler.use_classic_emitters(tmp_path) is True
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=2 " + compiler.FLAG
    clean_env.setenv("XLA_FLAGS", "--" + compiler.NAME + "=true")  # the user's own choice
    assert compiler.use_classic_emitters(tmp_path) is False
    assert os.environ["XLA_FLAGS"] == "--" + compiler.NAME + "=true"
    clean_env.delenv("XLA_FLAGS")
    clean_env.setenv(compiler.OFF, "1")
    assert compiler.use_classic_emitters(tmp_path) is False and "XLA_FLAGS" not in os.environ
    clean_env.delenv(compiler.OFF)
    assert compiler.use_classic_emitters(None) is False  # no cache folder: nothing asked, nothing set
    clean_env.setattr(compiler, "_backend_started", lambda: True)
    assert compiler.use_classic_emitters(tmp_path) is False and "XLA_FLAGS" not in os.environ


def test_the_probe_says_no_to_a_flag_xla_does_not_know(monkeypatch):
    # XLA aborts a process whose XLA_FLAGS holds an unknown flag: the child's answer must be False.
    monkeypatch.setattr(compiler, "FLAG", "--xla_wedgejax_no_such_flag=true")
    monkeypatch.setattr(compiler, "NAME", "xla_wedgejax_no_such_flag")
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    assert compiler.flag_supported() is False


def test_garbage_collector_thresholds_and_their_switch(monkeypatch):
    import gc

    before = gc.get_threshold()
    try:
        gc.set_threshold(700, 10, 10)  # Python's defaults
        monkeypatch.setenv(compiler.GC_OFF, "1")
        assert compiler.tune_garbage_collector() is False and gc.get_threshold() == (700, 10, 10)
        monkeypatch.delenv(compiler.GC_OFF)
        assert compiler.tune_garbage_collector() is True and gc.get_threshold() == compiler.GC_THRESHOLDS
        assert gc.get_freeze_count() > 0  # the modules imported so far are frozen
    finally:
        gc.set_threshold(*before)


def test_backend_started_in_this_process():
    import jax.numpy as jnp

    jnp.zeros(1).block_until_ready()
    assert compiler._backend_started() is True


# The square wedge decouples into two equal bouncers: its multipliers come in double pairs, where
# any root finder is only sqrt(eps) accurate (wedgejax.polynomial.polynomial_roots); simple roots
# agree to rounding.
RADIUS_RTOL = {"k11": 1e-12, "k21": 1e-12, "square21": 10 * np.sqrt(np.finfo(float).eps)}


def _atlases_in_a_child(xla_flags: str | None) -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env.pop("XLA_FLAGS", None)
    if xla_flags:
        env["XLA_FLAGS"] = xla_flags
    script = pathlib.Path(__file__).with_name("emitter_atlases.py")
    proc = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_classic_emitters_give_the_default_emitters_classes():
    """Atlases of three families with XLA's default emitters and with the classic ones: the same
    existence, reasons and classes point for point; the radius to rounding.

    One side is this process, with the session's emitters (the classic ones where this jaxlib
    knows the flag: tests/conftest.py); the other a child process with the other setting.
    """
    from emitter_atlases import atlases

    classic_here = compiler.NAME in os.environ.get("XLA_FLAGS", "")
    if not classic_here and not compiler.flag_supported():
        return  # this jaxlib lacks the flag: the command line and this suite keep XLA's defaults
    here = atlases()
    there = _atlases_in_a_child(None if classic_here else compiler.FLAG)
    default, classic = (there, here) if classic_here else (here, there)
    for name, want in default.items():
        got = classic[name]
        for field in ("exists", "reason", "stability"):
            if field in want:
                np.testing.assert_array_equal(got[field], want[field], err_msg=f"{name} {field}")
        r0, r1 = np.array(want["spectral_radius"], float), np.array(got["spectral_radius"], float)
        np.testing.assert_array_equal(np.isnan(r0), np.isnan(r1), err_msg=name)
        np.testing.assert_allclose(r1, r0, rtol=RADIUS_RTOL[name], err_msg=name)
    # The grids decide something: stable and unstable points in each.
    for name in default:
        classes = set(np.ravel(default[name]["stability"]).astype(int))
        assert {0, 2} <= classes, (name, classes)


def test_block_kernels_of_large_sweeps_keep_xlas_default_emitters(monkeypatch):
    # The sweep's block kernels run faster with XLA's default emitters (benchmarks: the coexistence
    # and exact kernels up to 1.7 times slower with the classic ones): asked for explicitly wherever
    # XLA_FLAGS chose the classic ones, for a large sweep or one of unknown size. A small sweep
    # keeps the classic ones (it is mostly compilation); its classes are compared above.
    from wedgejax.sweep import engine

    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=1 " + compiler.FLAG)
    assert engine._block_compiler_options() == {compiler.NAME: True}
    assert engine._block_compiler_options("cpu", engine.SMALL_SWEEP + 1) == {compiler.NAME: True}
    assert engine._block_compiler_options("cpu", engine.SMALL_SWEEP) is None
    assert engine._block_compiler_options("gpu") is None  # an XLA:CPU option: not given to other backends
    monkeypatch.delenv("XLA_FLAGS")
    assert engine._block_compiler_options() is None  # an XLA that may not know the option is not asked
    assert engine._block_compiler_options("cpu", 10**7) is None
