"""``wedgejax figures``: regenerate the paper's figures (all of them, or those named).

Registered by :data:`wedgejax.cli.VERB_MODULES`. Building the parser imports neither matplotlib nor
the figure modules; a figure's module is imported when it is made.
"""

from __future__ import annotations

import pathlib
import sys
import time

from wedgejax.sweep.progress import bar

from . import FIGURES, _common, available, load

FORMATS = ("png", "pdf", "svg")


def timing_table(rows, total: float, mode: str) -> str:
    """Return the per-figure timing table printed at the end of a run: ``rows`` of (name, seconds, files)."""
    lines = [f"timings ({mode}):", f"  {'figure':10s} {'seconds':>8s} {'files':>6s}"]
    lines += [f"  {name:10s} {seconds:8.1f} {files:6d}" for name, seconds, files in rows]
    lines.append(f"  {'total':10s} {total:8.1f} {sum(r[2] for r in rows):6d}")
    return "\n".join(lines)


def run(names, out: str, quick: bool, fmt: str, stream=None) -> list[pathlib.Path]:
    """Make the figures ``names`` (all offered ones if empty) into ``out``; return the files written.

    Progress goes to ``stream`` (stderr): one line before and after each figure, the progress lines
    of the slow figures in between (:class:`wedgejax.figures._common.Steps`), and at the end a
    table of the seconds each figure took (:func:`timing_table`). Raises :class:`wedgejax.cli.UserError` for a
    name that is not offered, an unknown format, or an output folder that cannot be made.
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

    written: list[pathlib.Path] = []
    timings = []
    start = time.perf_counter()
    mode = "quick" if quick else "full resolution"
    previous, _common.STREAM = _common.STREAM, stream  # the figures' own progress lines (_common.Steps)
    try:
        for i, name in enumerate(names):
            module = load(name)
            print(f"{bar(i, len(names))} {name}: {module.TITLE} ({mode}) ...", file=stream, flush=True)
            t0 = time.perf_counter()
            paths = module.make(out_dir, quick, fmt)
            seconds = time.perf_counter() - t0
            written.extend(paths)
            timings.append((name, seconds, len(paths)))
            shown = ", ".join(str(p) for p in paths)
            print(f"{bar(i + 1, len(names))} {name}: done in {seconds:.1f} s -> {shown}", file=stream, flush=True)
    finally:
        _common.STREAM = previous
    total = time.perf_counter() - start
    print(f"wedgejax figures: {len(names)} figure(s), {len(written)} file(s) in {out_dir} ({total:.1f} s)",
          file=stream, flush=True)
    print(timing_table(timings, total, mode), file=stream, flush=True)
    return written


def _handler(args) -> int:
    if args.list:
        for name in available():
            print(f"{name:10s} {load(name).TITLE}")
        return 0
    run(args.names, args.out, args.quick, args.format)
    return 0


def register(subparsers) -> None:
    """Add the ``figures`` verb."""
    p = subparsers.add_parser(
        "figures",
        help="regenerate the paper's figures (PNG/PDF/SVG + the data behind each)",
        description="Regenerate the figures of Ronsse, Lefevre & Sepulchre (2007) from the maps, with the "
        "data behind each (JSON) beside it. Without names, makes all of them. "
        "Names: " + ", ".join(available()) + ".",
    )
    p.add_argument("names", nargs="*", metavar="NAME", help="figures to make (default: all; see --list)")
    p.add_argument("--quick", action="store_true", help="low resolution, all figures in about a minute")
    p.add_argument("--out", default="figures", help="output folder (default: ./figures)")
    p.add_argument("--format", default="png", help="image format: png (default), pdf or svg")
    p.add_argument("--list", action="store_true", help="list the figure names and titles, make nothing")
    p.set_defaults(func=_handler)
