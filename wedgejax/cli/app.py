"""The ``wedgejax`` program: one parser of every verb, float64, the compilation cache, one-line errors.

Each verb lives in a module with ``register(subparsers)`` (:data:`VERB_MODULES`); building the
parser imports none of JAX, so ``wedgejax --help`` and ``wedgejax VERB --help`` are instant, and
each verb imports what it computes with inside its handler.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys

from .args import Default, UserError, refuse_unused

# Modules that register verbs, in the order --help lists them.
VERB_MODULES = (
    "wedgejax.cli.orbit",  # orbit
    "wedgejax.cli_sweep",  # sweep
    "wedgejax.cli.boundary",  # boundary
    "wedgejax.cli.trace",  # trace
    "wedgejax.cli.design",  # design
    "wedgejax.cli.calibrate",  # calibrate
    "wedgejax.cli_branch",  # branch, orbits (where installed)
    "wedgejax.cli_explore",  # explore (where installed)
    "wedgejax.cli.simulate",  # simulate
    "wedgejax.cli.basins",  # basins
    "wedgejax.cli.animate",  # animate
    "wedgejax.figures.cli",  # figures
)
OPTIONAL_MODULES = ("wedgejax.cli_branch", "wedgejax.cli_explore")


class HelpFormatter(argparse.HelpFormatter):
    """Help that shows every default that is a value: ``(default: 30)``.

    Flags (``store_true``), options without a default and help texts that state their default
    themselves are left as written.
    """

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (default is None or default is False or default is argparse.SUPPRESS or "default" in text
                or not action.option_strings or isinstance(action, argparse._VersionAction)):
            return text
        shown = str(default) if isinstance(default, Default | str) else f"{default:.6g}" if isinstance(
            default, float) else str(default)
        return f"{text} (default: {shown.replace('%', '%%')})"


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``wedgejax VERB: error: ...``), exit status 2."""

    def __init__(self, *args, formatter_class=HelpFormatter, **kwargs):
        super().__init__(*args, formatter_class=formatter_class, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        # argparse drops the value of ``--option=--`` and leaves the option an empty list, never
        # converted by its type: refuse it here, for every verb, as the bad value it is.
        for arg in sys.argv[1:] if args is None else args:
            if isinstance(arg, str) and arg.startswith("--") and arg.endswith("=--"):
                self.error(f"argument {arg.split('=', 1)[0]}: expected a value, not '--'")
        return super().parse_known_args(args, namespace)


def _version() -> str:
    from .. import __version__

    return __version__


def build_parser() -> argparse.ArgumentParser:
    """Return the parser of every verb (imports no numerical module)."""
    parser = Parser(prog="wedgejax", description="Stability of bounce-juggling orbits in the vibrating wedge "
                    "billiard (Ronsse, Lefevre & Sepulchre 2006). Angles in degrees, lengths in metres, times in "
                    "seconds; `wedgejax VERB --help` gives every option's unit and default.")
    parser.add_argument("--version", action="version", version=f"wedgejax {_version()}")
    subparsers = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=Parser)
    for name in VERB_MODULES:
        if name in OPTIONAL_MODULES and importlib.util.find_spec(name) is None:
            continue
        importlib.import_module(name).register(subparsers)
    return parser


def _prepare_jax() -> None:
    """float64 (stability is decided near |lambda| = 1), XLA's faster-compiling CPU emitters, the compilation
    cache, and a garbage collector tuned for tracing (:func:`wedgejax.cli.compiler.tune_garbage_collector`)."""
    from .cache import cache_dir, enable_compilation_cache
    from .compiler import tune_garbage_collector, use_classic_emitters

    use_classic_emitters(cache_dir())  # before JAX starts its backend (see wedgejax.cli.compiler)
    import jax

    jax.config.update("jax_enable_x64", True)
    enable_compilation_cache()
    tune_garbage_collector()  # after JAX's import: its modules are frozen with the rest


def _memory_message(err) -> str | None:
    text = str(err)
    if "RESOURCE_EXHAUSTED" in text or "Out of memory" in text or "out of memory" in text:
        return "not enough memory for this computation: " + text.strip().splitlines()[0][:200]
    return None


def main(argv=None) -> int:
    """Run ``wedgejax`` with ``argv`` (default ``sys.argv[1:]``); return the exit status.

    0: done; 2: bad input, one line on stderr; 1: an internal error, one line (``WEDGEJAX_DEBUG=1``
    shows its traceback); 130: interrupted.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, --version, or a usage error already printed
        return stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 2)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    prog = f"wedgejax {args.verb}"
    try:
        _prepare_jax()  # before any family is looked up: their modules import JAX
        refuse_unused(args)
        return int(args.func(args) or 0)
    except UserError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `wedgejax orbit | head -1`
        sys.stdout = None
        return 0
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"{prog}: error: not enough memory for this computation; ask for a smaller one", file=sys.stderr)
        return 2
    except OSError as err:  # a file that cannot be read or written, whatever the verb
        where = f" {err.filename}" if err.filename else ""
        print(f"{prog}: error:{where}: {err.strerror or err}", file=sys.stderr)
        return 2
    except Exception as err:  # noqa: BLE001 -- no traceback on any input
        if os.environ.get("WEDGEJAX_DEBUG"):
            raise
        memory = _memory_message(err)
        if memory:
            print(f"{prog}: error: {memory}", file=sys.stderr)
            return 2
        text = " ".join(str(err).split())[:300]
        print(f"{prog}: internal error: {type(err).__name__}: {text} (please report it; WEDGEJAX_DEBUG=1 shows "
              "the traceback)", file=sys.stderr)
        return 1
