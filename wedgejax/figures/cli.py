"""``wedgejax figures``: regenerate the paper's figures (all of them, or those named).

Registered by :data:`wedgejax.cli.VERB_MODULES`. Building the parser imports neither matplotlib nor
the figure modules; a figure's module is imported when it is made.
"""

from __future__ import annotations

import functools
import os
import pathlib
import sys
import time

from wedgejax.sweep.progress import bar

from . import FIGURES, _common, available, load

FORMATS = ("png", "pdf", "svg")
# Seconds of each figure at full resolution, alone on the 2-core machine of figures/README.md (2026-12-22):
# the workers of ``--jobs`` take the longest first, so that no long figure starts last.
COST = {"fig8": 44, "fig7": 36, "fig11": 28, "basins": 23, "coexistence": 22, "lyapunov": 12, "exact": 11,
        "band43": 7, "fig3": 4, "cascade": 4, "fig4": 3, "table1": 1}
MAX_DEFAULT_JOBS = 4


def default_jobs(count: int) -> int:
    """Return the worker processes for ``count`` figures: the CPUs this process may use, at most 4 and ``count``."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, MAX_DEFAULT_JOBS, count))


def timing_table(rows, total: float, mode: str) -> str:
    """Return the per-figure timing table printed at the end of a run: ``rows`` of (name, seconds, compile, files).

    ``compile``: the part of a figure's seconds that XLA spent compiling its programs, or loading them
    from the cache folder (:func:`_compile_clock`); the rest is tracing, computing and drawing.
    """
    lines = [f"timings ({mode}):", f"  {'figure':10s} {'seconds':>8s} {'compile':>8s} {'files':>6s}"]
    lines += [f"  {name:10s} {seconds:8.1f} {compile_s:8.1f} {files:6d}" for name, seconds, compile_s, files in rows]
    lines.append(f"  {'total':10s} {total:8.1f} {'':>8s} {sum(r[3] for r in rows):6d}")
    return "\n".join(lines)


def run(names, out: str, quick: bool, fmt: str, stream=None, jobs: int | None = 1) -> list[pathlib.Path]:
    """Make the figures ``names`` (all offered ones if empty) into ``out``; return the files written.

    Progress goes to ``stream`` (stderr): one line before and after each figure, the progress lines
    of the slow figures in between (:class:`wedgejax.figures._common.Steps`), and at the end a
    table of the seconds each figure took (:func:`timing_table`). Raises :class:`wedgejax.cli.UserError` for a
    name that is not offered, an unknown format, or an output folder that cannot be made.

    ``jobs > 1`` makes the figures in that many worker processes (:func:`_run_parallel`; None: one
    per CPU, :func:`default_jobs`); the figures are independent, so each one's files are those of the
    serial run.
    """
    from wedgejax.cli import UserError

    offered = available()
    names = list(dict.fromkeys(names)) or offered
    unknown = [n for n in names if n not in offered]
    if unknown:
        missing = [n for n in unknown if n in FIGURES]
        note = f" ({', '.join(missing)}: module not installed yet)" if missing else ""
        raise UserError(f"unknown figure {', '.join(map(repr, unknown))}{note}; valid names: {', '.join(offered)}")
    if fmt not in FORMATS:
        raise UserError(f"unknown format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    stream = sys.stderr if stream is None else stream  # looked up now: sys.stderr may have been replaced
    out_dir = pathlib.Path(out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"cannot create the output folder {str(out_dir)!r}: {err.strerror or err}") from None
    if not out_dir.is_dir():
        raise UserError(f"--out {str(out_dir)!r} is not a folder")

    start = time.perf_counter()
    mode = _mode(quick)
    jobs = max(1, min(default_jobs(len(names)) if jobs is None else int(jobs), len(names)))
    if jobs > 1:
        made = _run_parallel(names, out_dir, quick, fmt, stream, jobs)
    else:
        made = {}
        previous, _common.STREAM = _common.STREAM, stream  # the figures' own progress lines (_common.Steps)
        try:
            for i, name in enumerate(names):
                module = load(name)
                print(f"{bar(i, len(names))} {name}: {module.TITLE} ({mode}) ...", file=stream, flush=True)
                made[name] = _make(name, out_dir, quick, fmt)
                _report_done(name, *made[name], i + 1, len(names), stream)
        finally:
            _common.STREAM = previous
    written = [p for name in names for p in made[name][0]]
    timings = [(name, made[name][1], made[name][2], len(made[name][0])) for name in names]
    total = time.perf_counter() - start
    workers = f", {jobs} processes" if jobs > 1 else ""
    print(f"wedgejax figures: {len(names)} figure(s), {len(written)} file(s) in {out_dir} ({total:.1f} s{workers})",
          file=stream, flush=True)
    print(timing_table(timings, total, mode), file=stream, flush=True)
    return written


def _mode(quick: bool) -> str:
    return "quick" if quick else "full resolution"


def _make(name: str, out_dir: pathlib.Path, quick: bool, fmt: str):
    """Return ``(paths, seconds, compile seconds)``: figure ``name`` made into ``out_dir`` (:func:`timing_table`)."""
    clock = _compile_clock()
    t0, c0 = time.perf_counter(), clock[0]
    paths = load(name).make(out_dir, quick, fmt)
    return paths, time.perf_counter() - t0, clock[0] - c0


@functools.cache
def _compile_clock() -> list:
    """Return ``[seconds]``: the time XLA has spent compiling (or loading from the cache) in this process so far.

    A listener of JAX's monitoring events adds the duration of each backend compilation (JAX's event
    ``/jax/core/compile/backend_compile_duration``, the one its compile log reports); one per process,
    registered on the first call. Tracing is not counted: nested traces would be counted twice.
    """
    import jax

    total = [0.0]

    def listen(event: str, duration: float, **_) -> None:
        if event == "/jax/core/compile/backend_compile_duration":
            total[0] += duration

    jax.monitoring.register_event_duration_secs_listener(listen)
    return total


def _report_done(name, paths, seconds, compile_s, done, total, stream) -> None:
    shown = ", ".join(str(p) for p in paths)
    print(f"{bar(done, total)} {name}: done in {seconds:.1f} s -> {shown}", file=stream, flush=True)


def _worker_start() -> None:
    """Prepare a worker process as the command line prepares itself (float64, compiler flags, the cache).

    Before JAX starts its backend: a GPU is shared by the workers, so each allocates its memory as it
    needs it (``XLA_PYTHON_CLIENT_PREALLOCATE=false`` unless the user set it) instead of taking 75 % of it.
    """
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    from wedgejax.cli.app import _prepare_jax

    _prepare_jax()


def _worker_make(name: str, out_dir: pathlib.Path, quick: bool, fmt: str):
    """Make figure ``name`` in a worker process; its progress lines go to the worker's stderr."""
    print(f"    {name}: {load(name).TITLE} ({_mode(quick)}) ...", file=sys.stderr, flush=True)
    return _make(name, out_dir, quick, fmt)


def _run_parallel(names, out_dir: pathlib.Path, quick: bool, fmt: str, stream, jobs: int) -> dict:
    """Return ``{name: (paths, seconds, compile seconds)}``: the figures made by ``jobs`` worker processes.

    The longest figures go first. Workers are started fresh (``spawn``: JAX cannot be forked once
    started) and prepared as the command line is (:func:`_worker_start`); they share the cache
    folder, so a program one of them compiled is loaded by the others.
    """
    import concurrent.futures as cf
    import multiprocessing

    order = sorted(names, key=lambda n: -COST.get(n, 10))
    print(f"wedgejax figures: {len(names)} figure(s) in {jobs} worker processes (--jobs 1: one process)",
          file=stream, flush=True)
    made = {}
    pool = cf.ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_start)
    try:
        futures = {pool.submit(_worker_make, name, out_dir, quick, fmt): name for name in order}
        for future in cf.as_completed(futures):
            name = futures[future]
            made[name] = future.result()
            _report_done(name, *made[name], len(made), len(names), stream)
    except BaseException:  # an error in a figure, or Ctrl-C: stop the other figures now
        _stop(pool)
        raise
    pool.shutdown()
    return made


def _stop(pool) -> None:
    """Cancel the figures not started and end the worker processes (a worker catches Ctrl-C and goes on).

    Each worker is terminated and waited for, so that none is left running when the command returns.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())  # shutdown forgets them
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
    else:
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
    for process in processes:
        process.join()


def _handler(args) -> int:
    if args.list:
        for name in available():
            print(f"{name:10s} {load(name).TITLE}")
        return 0
    run(args.names, args.out, args.quick, args.format, jobs=args.jobs)
    return 0


def _jobs(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"--jobs must be a whole number >= 1, got {text!r}")
    return value


def register(subparsers) -> None:
    """Add the ``figures`` verb."""
    p = subparsers.add_parser(
        "figures",
        help="regenerate the paper's figures (PNG/PDF/SVG + the data behind each)",
        description="Regenerate the figures of Ronsse, Lefevre & Sepulchre (2006) from the maps, with the "
        "data behind each (JSON) beside it. Without names, makes all of them. "
        "Names: " + ", ".join(available()) + ".",
    )
    p.add_argument("names", nargs="*", metavar="NAME", help="figures to make (default: all; see --list)")
    p.add_argument("--quick", action="store_true", help="low resolution, all figures in about a minute")
    p.add_argument("--out", default="figures", help="output folder (default: ./figures)")
    p.add_argument("--format", default="png", help="image format: png (default), pdf or svg")
    p.add_argument("--list", action="store_true", help="list the figure names and titles, make nothing")
    p.add_argument("--jobs", type=_jobs, default=None, metavar="N",
                   help=f"make the figures in N worker processes (default: the CPUs, at most {MAX_DEFAULT_JOBS}; "
                   "1: in this process)")
    p.set_defaults(func=_handler)
