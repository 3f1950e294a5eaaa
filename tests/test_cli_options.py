"""Every option of every verb is honoured or refused (issue 12).

The test walks the parser (:func:`wedgejax.cli.build_parser`): each option of each verb must have
a case below, or a place in :data:`ALLOWED` with the reason it cannot change a result. A case runs
the verb in-process on a cheap base command and again with the option changed, and checks that
something the user gets changed (stdout, a file written, or the arguments that reached the
library's computation) or, where the case says so, that the option is refused with one error line
and exit status 2. The heavy computations (boundary search, continuation, optax descents, sweeps,
animation rendering, figures) are replaced by recorders of their arguments: whether an option
reaches the computation is what is tested here; what the computation returns is tested beside it.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import pathlib
import sys
import types

import numpy as np
import pytest

from wedgejax.cli import build_parser, main

# In-process calls must not fill the user's compilation cache (tests/conftest.py may set this for all).
os.environ.setdefault("WEDGEJAX_NO_CACHE", "1")

# Options that cannot change a result, each with the reason.
ALLOWED = {
    ("*", "--help"): "prints the help and exits",
    ("sweep", "--distributed"): "joins a jax.distributed cluster: needs several processes (cluster tests)",
    ("sweep", "--timeout"): "seconds to wait for other processes: only with a cluster",
    ("sweep", "--no-resume"): "changes the work done, not the result: an atlas resumed or recomputed is identical "
                              "(tests/test_sweep.py checks resume)",
    ("figures", "--jobs"): "changes the work done, not the result: tests/test_figures.py checks that the files of "
                           "--jobs 2 equal those of one process (its other case here: 0 is refused)",
}
# Verbs registered by modules whose owners add their cases here (the test still requires that
# their parsers exist and build).
OTHER_OWNERS = {"explore", "branch", "orbits"}

REFUSED = "refused"

# verb -> (base argv after the verb, {option: [(extra argv, expectation)]}); {out} is a folder.
ORBIT = ["--theta", "30", "--e", "0.5", "--amplitude", "10"]
CASES = {
    "orbit": (ORBIT + ["--json"], {
        "--model": [(["--model", "linear", "--amplitude", "0.3"], None)],
        "--n": [(["--n", "2"], None)],
        "--m": [(["--n", "3", "--m", "2"], None)],
        "--theta": [(["--theta", "35"], None), (["--model", "square", "--theta", "35"], REFUSED)],
        "--e": [(["--e", "0.4"], None)],
        "--amplitude": [(["--amplitude", "11"], None)],
        "--omega": [(["--omega", "7"], None)],
        "--g": [(["--g", "9"], None)],
        "--json": [(["--theta", "30"], "text")],
    }),
    "boundary": (["--range", "1:20", "--json"], {
        "--model": [(["--model", "linear", "--range", "0.01:1"], None)],
        "--n": [(["--n", "2"], None)],
        "--m": [(["--n", "2", "--m", "2"], ("vs", ["--n", "2"])), (["--m", "2"], REFUSED)],
        "--theta": [(["--theta", "35"], None), (["--param", "theta", "--theta", "35", "--range", "10:20"], REFUSED)],
        "--e": [(["--e", "0.4"], None)],
        "--amplitude": [(["--amplitude", "5"], REFUSED), (["--param", "e", "--amplitude", "5", "--range", "0:1"],
                                                           None)],
        "--omega": [(["--omega", "7"], None)],
        "--g": [(["--g", "9"], None)],
        "--param": [(["--param", "e", "--range", "0.1:0.9"], None)],
        "--range": [(["--range", "2:20"], None)],
        "--samples": [(["--samples", "64"], None)],
        "--json": [(["--e", "0.5"], "text")],
    }),
    "trace": (["--x-range", "20:40", "--y-range", "1:20", "--coarse", "4x4", "--max-points", "10",
               "--out", "{out}/c.json"], {
        "--model": [(["--model", "linear", "--y-range", "0.01:1"], None)],
        "--n": [(["--n", "2"], None)],
        "--m": [(["--n", "2", "--m", "2"], ("vs", ["--n", "2"])), (["--m", "2"], REFUSED)],
        "--theta": [(["--theta", "35"], REFUSED), (["--x", "e", "--x-range", "0.1:0.9", "--theta", "35"], None)],
        "--e": [(["--e", "0.4"], None)],
        "--amplitude": [(["--amplitude", "5"], REFUSED)],
        "--omega": [(["--omega", "7"], None)],
        "--g": [(["--g", "9"], None)],
        "--x": [(["--x", "e", "--x-range", "0.1:0.9"], None)],
        "--x-range": [(["--x-range", "21:40"], None)],
        "--y": [(["--y", "e", "--y-range", "0.1:0.9"], None)],
        "--y-range": [(["--y-range", "2:20"], None)],
        "--coarse": [(["--coarse", "5x4"], None)],
        "--max-points": [(["--max-points", "11"], None)],
        "--out": [(["--out", "{out}/d.json"], None)],
        "--json": [(["--json"], None)],
    }),
    "design": (["--e", "0.5", "--steps", "2", "--json"], {
        "--model": [(["--model", "linear"], None)],
        "--n": [(["--n", "2"], None)],
        "--m": [(["--n", "2", "--m", "2"], ("vs", ["--n", "2"])), (["--m", "2"], REFUSED)],
        "--theta": [(["--theta", "30"], None), (["--theta", "30", "--theta-range", "10:50"], REFUSED)],
        "--e": [(["--e", "0.4"], None)],
        "--omega": [(["--omega", "7"], None)],
        "--g": [(["--g", "9"], None)],
        "--theta-range": [(["--theta-range", "10:50"], None)],
        "--amplitude-range": [(["--amplitude-range", "1:30"], None)],
        "--steps": [(["--steps", "3"], None)],
        "--json": [(["--e", "0.5"], "text")],
    }),
    "calibrate": (["--observations", "30:7:8,35:8:9", "--steps", "2", "--json"], {
        "--model": [(["--model", "linear"], None)],
        "--n": [(["--n", "2"], None)],
        "--m": [(["--n", "2", "--m", "2"], ("vs", ["--n", "2"])), (["--m", "2"], REFUSED)],
        "--theta": [(["--theta", "30"], REFUSED)],
        "--e": [(["--e", "0.5"], REFUSED)],
        "--omega": [(["--omega", "7"], None)],
        "--g": [(["--g", "9"], None)],
        "--observations": [(["--observations", "30:7:8"], None)],
        "--e0": [(["--e0", "0.4"], None)],
        "--amplitude-range": [(["--amplitude-range", "1:30"], None)],
        "--steps": [(["--steps", "3"], None)],
        "--json": [(["--steps", "2"], "text")],
    }),
    "simulate": (ORBIT + ["--amplitude", "7.5", "--impacts", "6", "--json"], {
        "--model": [(["--model", "linear", "--amplitude", "0.3"], None)],
        "--n": [(["--n", "3", "--m", "2", "--amplitude", "8"], None)],
        "--m": [(["--n", "3", "--m", "2", "--amplitude", "8"], None), (["--m", "2"], REFUSED)],
        "--theta": [(["--theta", "28"], None)],
        "--e": [(["--e", "0.6"], None)],
        "--amplitude": [(["--amplitude", "8"], None)],
        "--omega": [(["--omega", "7"], None)],
        "--g": [(["--g", "9"], None)],
        "--impacts": [(["--impacts", "7"], None)],
        "--perturb": [(["--perturb", "1e-4"], None)],
        "--seed": [(["--perturb", "1e-4", "--seed", "1"], ("vs", ["--perturb", "1e-4"]))],
        "--start": [(["--start", "0,9.8,2.45,0.8"], None)],
        "--out": [(["--out", "{out}/run.npz"], None)],
        "--json": [(["--impacts", "6"], "text")],
    }),
    "basins": (ORBIT + ["--amplitude", "7.5", "--x-range=-0.2:0.2:3", "--y-range=-0.05:0.05:3", "--impacts", "8",
                        "--json"], {
        "--model": [(["--model", "linear", "--amplitude", "0.3"], None)],
        "--n": [(["--n", "3", "--m", "2", "--amplitude", "8"], None)],
        "--m": [(["--n", "3", "--m", "2", "--amplitude", "8"], None), (["--m", "2"], REFUSED)],
        "--theta": [(["--theta", "28"], None)],
        "--e": [(["--e", "0.6"], None)],
        "--amplitude": [(["--amplitude", "8"], None)],
        "--omega": [(["--omega", "7"], None)],
        "--g": [(["--g", "9"], None)],
        "--x": [(["--x", "r"], None)],
        "--y": [(["--y", "vr"], None)],
        "--x-range": [(["--x-range=-0.3:0.3:3"], None)],
        "--y-range": [(["--y-range=-0.06:0.06:3"], None)],
        "--absolute": [(["--absolute"], None)],
        "--impacts": [(["--impacts", "10"], None)],
        "--max-period": [(["--max-period", "2"], None)],
        "--out": [(["--out", "{out}/b.npz"], None)],
        "--json": [(["--impacts", "8"], "text")],
    }),
    "animate": (ORBIT + ["--amplitude", "7.5", "--duration", "0.5", "--fps", "4", "--out", "{out}/a.gif"], {
        "--model": [(["--model", "linear", "--amplitude", "0.3"], None)],
        "--n": [(["--n", "3", "--m", "2", "--amplitude", "8"], None)],
        "--m": [(["--n", "3", "--m", "2", "--amplitude", "8"], None), (["--m", "2"], REFUSED)],
        "--theta": [(["--theta", "28"], None)],
        "--e": [(["--e", "0.6"], None)],
        "--amplitude": [(["--amplitude", "8"], None)],
        "--omega": [(["--omega", "7"], None)],
        "--g": [(["--g", "9"], None)],
        "--out": [(["--out", "{out}/b.gif"], None), (["--out", "{out}/b.avi"], REFUSED)],
        "--pucks": [(["--pucks", "2"], None)],
        "--separation": [(["--pucks", "2", "--separation", "0.3"], ("vs", ["--pucks", "2"]))],
        "--duration": [(["--duration", "0.75"], None)],
        "--fps": [(["--fps", "6"], None)],
        "--dpi": [(["--dpi", "60"], None)],
        "--perturb": [(["--perturb", "1e-3"], None)],
        "--seed": [(["--perturb", "1e-3", "--seed", "1"], ("vs", ["--perturb", "1e-3"]))],
    }),
    "sweep": (["--theta", "20:40:3", "--e", "0.5", "--amplitude", "5:15:3", "--out", "{out}/s.npz", "--quiet"], {
        "--model": [(["--model", "linear", "--amplitude", "0.1:0.5:3"], None)],
        "--n": [(["--n", "2"], None)],
        "--m": [(["--n", "2", "--m", "2"], ("vs", ["--n", "2"])), (["--m", "2"], REFUSED)],
        "--theta": [(["--theta", "20:40:4"], None)],
        "--e": [(["--e", "0.4"], None)],
        "--amplitude": [(["--amplitude", "5:15:4"], None)],
        "--omega": [(["--omega", "7"], None)],
        "--g": [(["--g", "9"], None)],
        "--out": [(["--out", "{out}/t.npz"], None)],
        "--chunk-size": [(["--chunk-size", "4"], None)],
        "--multipliers": [(["--multipliers"], None)],
        "--state": [(["--state"], None), (["--no-state"], None)],
        "--coexistence": [(["--coexistence"], None)],
        "--no-radius": [(["--no-radius"], None)],
        "--precision": [(["--no-state", "--precision", "mixed"], ("vs", ["--no-state"])),
                        (["--state", "--precision", "mixed"], REFUSED)],
        "--quiet": [(["--out", "{out}/s.npz"], "without-quiet")],
        "--no-resume": [],
        "--parallel": [(["--parallel", "mesh"], None)],
        "--distributed": [],
        "--coordinator": [(["--coordinator", "127.0.0.1:1"], REFUSED)],
        "--num-processes": [(["--num-processes", "2"], REFUSED)],
        "--process-id": [(["--process-id", "0"], REFUSED)],
        "--timeout": [],
    }),
    "figures": (["--out", "{out}", "fake"], {
        "names": [(["fake", "fake2"], "replace-names")],
        "--quick": [(["--quick"], None)],
        "--out": [(["--out", "{out}/sub"], None)],
        "--format": [(["--format", "svg"], None), (["--format", "gif"], REFUSED)],
        "--list": [(["--list"], None)],
        "--jobs": [(["--jobs", "0"], REFUSED), (["--jobs", "two"], REFUSED)],
    }),
}


def _subparsers():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def _options(p: argparse.ArgumentParser) -> list[str]:
    """Return each option's first long name (a positional's dest)."""
    return [next(o for o in a.option_strings if o.startswith("--")) if a.option_strings else a.dest
            for a in p._actions]


def test_every_option_of_every_verb_has_a_case_or_a_reason():
    """New options must come with a case here (or a reason in ALLOWED)."""
    missing = []
    for verb, p in _subparsers().items():
        if verb in OTHER_OWNERS:
            continue
        assert verb in CASES, f"verb {verb!r} has no cases"
        cases = CASES[verb][1]
        for name in _options(p):
            if ("*", name) in ALLOWED or (verb, name) in ALLOWED:
                continue
            if not cases.get(name):
                missing.append(f"{verb} {name}")
    assert not missing, "options without a case: " + ", ".join(missing)
    for (verb, name), reason in ALLOWED.items():
        assert reason and (verb == "*" or name in _options(_subparsers()[verb]))


# ----------------------------------------------------------------------------------------
# Recorders of the heavy computations.
# ----------------------------------------------------------------------------------------


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray) or hasattr(x, "__array__"):
        a = np.asarray(x, dtype=float)
        with np.errstate(over="ignore", invalid="ignore"):  # 1e308 * 1e12 inside np.round: keep such values as they are
            rounded = np.round(a, 12)
        return np.where(np.isfinite(rounded) | ~np.isfinite(a), rounded, a).tolist()
    if isinstance(x, float):
        return round(x, 12)
    return x if isinstance(x, int | str | bool | type(None)) else repr(x)


@pytest.fixture()
def record(monkeypatch):
    """Replace the heavy computations by recorders; return the list of calls."""
    return install_recorders(monkeypatch)


def install_recorders(monkeypatch) -> list:
    """Replace the heavy computations by recorders of their arguments (also used by test_cli_hostile.py);
    return the list the calls are appended to."""
    import wedgejax.animate
    import wedgejax.boundary
    import wedgejax.continuation
    import wedgejax.figures
    import wedgejax.figures.cli
    import wedgejax.optimise
    import wedgejax.sweep

    calls = []

    def recorder(name, result):
        def fake(*args, **kwargs):
            calls.append(_jsonable([name, args, kwargs]))
            return result(*args, **kwargs)

        return fake

    monkeypatch.setattr(wedgejax.boundary, "find_boundaries",
                        recorder("find_boundaries", lambda *a, **k: wedgejax.boundary.BoundaryReport(
                            [], [], k["param"], k["lo"], k["hi"], 0)))
    def traced(*a, **k):
        return wedgejax.continuation.TraceResult([], [], k["x"], k["y"], k["x_range"], k["y_range"], 0, 0)

    monkeypatch.setattr(wedgejax.continuation, "trace_plane", recorder("trace_plane", traced))
    # The command line traces its planes together: one empty result per plane.
    monkeypatch.setattr(wedgejax.continuation, "trace_planes", recorder(
        "trace_planes", lambda *a, **k: [traced(*a, **k) for _ in k["fixed"]]))

    def designed(model, n, m, *, e, theta_range, amplitude_range, **kwargs):
        return wedgejax.optimise.DesignResult(theta_range[0], amplitude_range[0], e, 0.5, 0.5, "stable", (),
                                              (theta_range[0], amplitude_range[0], 0.6), np.zeros(0), 0)

    def calibrated(model, n, m, observations, **kwargs):
        return wedgejax.optimise.CalibrationResult(0.5, 0.0, np.zeros(0), 0, [tuple(o) for o in observations],
                                                   [("fold", "flip")] * len(observations))

    monkeypatch.setattr(wedgejax.optimise, "design", recorder("design", designed))
    monkeypatch.setattr(wedgejax.optimise, "calibrate", recorder("calibrate", calibrated))
    monkeypatch.setattr(wedgejax.sweep, "sweep", recorder("sweep", lambda *a, **k: None))
    monkeypatch.setattr(wedgejax.sweep, "summary", lambda atlas, out: "summary")

    def animation(frames, out, fps, dpi, title):
        calls.append(_jsonable(["write_animation", frames.t, np.nan_to_num(frames.balls), np.nan_to_num(frames.edges),
                                fps, dpi, title]))
        pathlib.Path(out).write_bytes(b"GIF89a")

    monkeypatch.setattr(wedgejax.animate, "write_animation", animation)

    def make(out_dir, quick, fmt, name="fake"):
        path = pathlib.Path(out_dir) / f"{name}.{fmt}"
        path.write_text(f"{name} quick={quick}")
        return [path]

    fake = types.SimpleNamespace(TITLE="a fake figure", make=make)
    fake2 = types.SimpleNamespace(TITLE="another", make=lambda o, q, f: make(o, q, f, "fake2"))
    modules = {"wedgejax.figures.fake": fake, "wedgejax.figures.fake2": fake2}
    monkeypatch.setitem(wedgejax.figures.FIGURES, "fake", "wedgejax.figures.fake")
    monkeypatch.setitem(wedgejax.figures.FIGURES, "fake2", "wedgejax.figures.fake2")
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    for module in (wedgejax.figures, wedgejax.figures.cli):
        monkeypatch.setattr(module, "available", lambda: ["fake", "fake2"])
        monkeypatch.setattr(module, "load", lambda name: modules[f"wedgejax.figures.{name}"])
    # The fake figures exist in this process only: no worker processes (--jobs 1 by default).
    monkeypatch.setattr(wedgejax.figures.cli, "default_jobs", lambda count: 1)
    return calls


def _files(folder: pathlib.Path) -> dict:
    out = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            if path.suffix == ".npz":
                with np.load(path, allow_pickle=False) as z:
                    out[str(path.relative_to(folder))] = {k: z[k].tobytes() for k in z.files}
            else:
                out[str(path.relative_to(folder))] = path.read_bytes()
    return out


def _outcome(argv, folder: pathlib.Path, calls: list, capsys):
    for path in sorted(folder.rglob("*"), reverse=True):
        path.unlink() if path.is_file() else path.rmdir()
    if "{out}/sub" in " ".join(argv):
        (folder / "sub").mkdir()
    argv = [a.replace("{out}", str(folder)) for a in argv]
    calls.clear()
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err, json.dumps(calls, sort_keys=True), _files(folder)


def _cases():
    for verb, (base, options) in CASES.items():
        for option, variants in options.items():
            for i, (extra, expect) in enumerate(variants):
                yield pytest.param(verb, base, option, extra, expect, id=f"{verb} {option} {i}")


@pytest.mark.parametrize("verb, base, option, extra, expect", list(_cases()))
def test_changing_an_option_changes_the_result_or_is_refused(verb, base, option, extra, expect, record, capsys,
                                                             tmp_path):
    if expect == "text":
        base_argv = [verb, *base]
        changed = [verb, *[a for a in base if a != "--json"], *extra]
    elif isinstance(expect, tuple):  # ("vs", extra argv of the reference)
        base_argv = [verb, *base, *expect[1]]
        changed = [verb, *base, *extra]
    elif expect == "without-quiet":
        base_argv = [verb, *base]
        changed = [verb, *[a for a in base if a != "--quiet"]]
    elif expect == "replace-names":
        base_argv = [verb, *base]
        changed = [verb, *[a for a in base if a != "fake"], *extra]
    else:
        base_argv = [verb, *base]
        changed = [verb, *base, *extra]
    reference = _outcome(base_argv, tmp_path, record, capsys)
    assert reference[0] == 0, reference[2]
    result = _outcome(changed, tmp_path, record, capsys)
    if expect == REFUSED:
        lines = result[2].strip().splitlines()
        assert result[0] == 2 and len(lines) == 1 and "error" in lines[0], result[2]
        return
    assert result[0] == 0, result[2]
    assert result[1:] != reference[1:], f"{' '.join(changed)} gives the same result as {' '.join(base_argv)}"


def test_help_shows_every_default_and_unit(capsys):
    """`--help` names the default of every option that has one (issue 12, 'defaults visible')."""
    for verb, p in _subparsers().items():
        if verb in OTHER_OWNERS:
            continue
        text = p.format_help()
        for action in p._actions:
            if action.option_strings and action.default not in (None, False, argparse.SUPPRESS) and action.help:
                assert "default" in p._get_formatter()._get_help_string(action), (verb, action.option_strings)
        if verb not in ("figures", "sweep"):
            assert "deg" in text
    stream = io.StringIO()
    _subparsers()["orbit"].print_help(stream)
    text = " ".join(stream.getvalue().split())
    for shown in ("(default: 30)", "(default: 0.5)", "(default: 10)", "(default: rotational)"):
        assert shown in text
