"""``wedgejax sweep``: a stability atlas over a (theta, e, amplitude) grid, written to ``.npz``.

Degrees on the command line (theta, and the amplitude of the rotational models), radians inside.
``--out`` keeps completed chunks in ``OUT.partial/`` so that an interrupted sweep resumes when the
same command is run again; with ``--distributed`` (or ``--coordinator``) several processes, on one
host or many, share the chunks through ``jax.distributed``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .cli import UserError, add_model_arguments, amplitude_to_internal, check_model_arguments, parse_grid

# The smallest result a point can have: exists, reason, stability (1 byte each; a sweep without the
# spectral radius keeps no more). The sweep checks its own need (with the radius, the state) itself.
MIN_BYTES_PER_POINT = 3


def _count(text: str) -> int:
    """Return the number of values ``text`` (a number or START:STOP:COUNT) will give, before building them."""
    from .cli import grid_count  # the command line's one range parser

    return grid_count(text)


def _check_size(args) -> None:
    """Refuse a grid whose results alone would not fit in memory, before allocating its axes."""
    from .sweep import SweepError, check_memory

    total = 1
    for text in (args.theta, args.e, args.amplitude):
        total *= _count(text)
    try:
        check_memory(total, MIN_BYTES_PER_POINT)
    except SweepError as err:
        raise UserError(str(err)) from None


def _initialise_distributed(args) -> None:
    explicit = [args.coordinator, args.num_processes, args.process_id]
    if not args.distributed and all(x is None for x in explicit):
        return
    import jax

    if args.coordinator is not None or args.num_processes is not None or args.process_id is not None:
        if any(x is None for x in explicit):
            raise UserError("--coordinator, --num-processes and --process-id go together (or use --distributed "
                            "for automatic cluster detection)")
        if args.num_processes < 1 or not 0 <= args.process_id < args.num_processes:
            raise UserError(f"--process-id {args.process_id} must lie in [0, --num-processes {args.num_processes})")
        jax.distributed.initialize(coordinator_address=args.coordinator, num_processes=args.num_processes,
                                   process_id=args.process_id, initialization_timeout=args.timeout)
    else:
        try:
            jax.distributed.initialize(initialization_timeout=args.timeout)
        except (ValueError, RuntimeError) as err:
            raise UserError(f"--distributed: no cluster detected ({err}); give --coordinator, --num-processes "
                            "and --process-id") from None


def _run_sweep(args) -> int:
    from .sweep import SweepError, summary, sweep

    if args.chunk_size < 1:
        raise UserError(f"--chunk-size {args.chunk_size} must be >= 1")
    _check_size(args)
    theta_deg = parse_grid(args.theta, "theta")
    e = parse_grid(args.e, "e")
    amplitude = parse_grid(args.amplitude, "amplitude")
    check_model_arguments(args.model, args.n, args.m, theta_deg, e, amplitude, args.omega, args.g)
    _initialise_distributed(args)
    if args.precision == "mixed" and (args.state or args.multipliers or args.coexistence):
        given = [o for o, v in (("--state", args.state), ("--multipliers", args.multipliers),
                                ("--coexistence", args.coexistence)) if v]
        raise UserError(f"--precision mixed is the block kernel's, which keeps no {', '.join(given)}: leave "
                        f"{'it' if len(given) == 1 else 'them'} out or use --precision float64")
    if args.quiet and not args.out:
        raise UserError("--quiet without --out would compute the atlas and show and keep nothing; give --out "
                        "FILE.npz")
    import jax

    from .cli.cache import program_store

    try:
        atlas = sweep(args.model, args.n, args.m, np.deg2rad(theta_deg), e,
                      amplitude_to_internal(args.model, amplitude), omega=args.omega, g=args.g,
                      chunk_size=args.chunk_size, multipliers=args.multipliers, state=args.state,
                      progress=False if args.quiet else None, out=args.out, parallel=args.parallel,
                      resume=not args.no_resume, coexistence=args.coexistence, radius=not args.no_radius,
                      precision=args.precision, programs=program_store())
    except SweepError as err:
        raise UserError(str(err)) from None
    except KeyboardInterrupt:
        if args.out:
            print(f"wedgejax sweep: completed chunks are kept in {args.out}.partial/; run the same command again to "
                  "resume", file=sys.stderr)
        raise
    if not args.quiet and jax.process_index() == 0:
        print(summary(atlas, args.out))
        if not args.out:
            print("Nothing was written: give --out FILE.npz to keep the atlas.")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep", help="stability atlas of an orbit family over a (theta, e, amplitude) grid",
        description="Compute, for every point of the grid theta x e x amplitude, whether the (n, m) orbit exists "
        "(and why not), its spectral radius and stability class; write them to an .npz file that numpy loads "
        "alone. Each of --theta, --e, --amplitude is START:STOP:COUNT (inclusive) or one number.",
    )
    add_model_arguments(p, grids=True)
    p.add_argument("--out", help="write the atlas here (.npz); completed chunks are kept in OUT.partial/ so that an "
                   "interrupted sweep resumes when the same command is run again. Without it only the summary is "
                   "printed and nothing is written")
    p.add_argument("--chunk-size", type=int, default=100_000, help="points per compiled call (bounds the working "
                   "memory; default 100000)")
    p.add_argument("--multipliers", action="store_true", help="also store the complex multipliers")
    p.add_argument("--state", action=argparse.BooleanOptionalAction, default=None,
                   help="store the fixed points and flight times (default: for grids of at most 1e7 points)")
    p.add_argument("--no-radius", action="store_true",
                   help="do not compute the spectral radius (stored as NaN; the classes are the same): the "
                        "fused period-one kernel is then many times faster")
    p.add_argument("--precision", choices=("float64", "mixed"), default="float64",
                   help="float64; or mixed: the block kernel in float32, every point near a decision recomputed in "
                   "float64, so existence and classes are float64's, the spectral radius is kept in float32 "
                   "(orbits of the fused kernel, without --state, --multipliers, --coexistence) (default: float64)")
    p.add_argument("--coexistence", action="store_true", help="also store, per point, how many orbits of the family "
                   "exist (every root of A(rho), both phase signs of period-one orbits) and how many are stable "
                   "(arrays orbits, stable_orbits; models rotational, linear, square)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.add_argument("--no-resume", action="store_true", help="recompute chunks kept by an earlier interrupted run")
    p.add_argument("--parallel", choices=("devices", "mesh"), default="devices",
                   help="devices: each local device runs the one-device program on its block (bit-identical to one "
                   "device; default); mesh: one shard_map program over a jax.sharding.Mesh")
    d = p.add_argument_group("several processes or hosts (jax.distributed)")
    d.add_argument("--distributed", action="store_true",
                   help="join a jax.distributed run, detecting the cluster (SLURM, Open MPI, ...) automatically")
    d.add_argument("--coordinator", metavar="HOST:PORT",
                   help="address of process 0 (with --num-processes, --process-id)")
    d.add_argument("--num-processes", type=int, help="number of processes taking part")
    d.add_argument("--process-id", type=int, help="this process's index, 0 .. num-processes - 1")
    d.add_argument("--timeout", type=int, default=300, help="seconds to wait for the other processes (default 300)")
    p.set_defaults(func=_run_sweep)
