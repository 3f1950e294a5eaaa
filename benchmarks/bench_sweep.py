"""Benchmark: stability atlases with wedgejax against a NumPy implementation and a plain Python loop.

Two atlases, each computed three ways side by side in this process on the same grid:

* the rotational wedge's period-one (1, 1) orbit over (theta, A) at e = 0.5 (4-D return map, eq. (65));
* the period-two orbits of the fixed elastic wedge over (theta, tau_1) (Fig. 4; 3-D map, one
  multiplier 1 divided out).

Ways: ``wedgejax`` (:func:`wedgejax.sweep.sweep` / :func:`wedgejax.sweep.map_grid`: jit + vmap in
chunks, Jacobian by ``jacfwd``, Schur-Cohn test and closed-form roots), ``numpy`` (the same closed
forms and maps written in NumPy, vectorised over the grid, central finite-difference Jacobian,
``numpy.linalg.eigvals``), ``python`` (the same per point with ``math`` and a 4x4 / 3x3
``numpy.linalg.eigvals`` per point, timed on a sample). Compile time is reported apart from run
time. ``--memory`` measures peak memory (VmHWM) of a fresh process against the grid size.

    python benchmarks/bench_sweep.py                 # 1000 x 1000 grids
    python benchmarks/bench_sweep.py --side 300      # smaller
    python benchmarks/bench_sweep.py --memory 1e4 1e5 1e6 1e7
    python benchmarks/bench_sweep.py --huge          # one 10^8-point (theta, e, A) cube
    python benchmarks/bench_sweep.py --chunks 1e4 1e5 1e6
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time

import numpy as np

G, OMEGA = 9.81, 2.0 * np.pi


# ----------------------------------------------------------------------------------------
# NumPy: the same closed forms and maps, vectorised over the grid.
# ----------------------------------------------------------------------------------------


def np_fly(vr, vn, r, alpha, g):
    a2 = alpha**2
    b = (2.0 * vr + (a2 - 1.0) * vn) / (1.0 + a2)
    vn_minus = np.sqrt(b**2 + 4.0 * g * r / (1.0 + a2))
    vr_minus = vn - vr - vn_minus
    time_ = (vn_minus + b) / g
    r_next = r + (vr**2 - vr_minus**2 + a2 * (vn**2 - vn_minus**2)) / (2.0 * g)
    return vr_minus, vn_minus, r_next, time_


def np_rotational_step(x, theta, e, amplitude, omega, g, phi):
    """One impact of the rotational wedge, eqs. (59)-(64); ``x`` has shape (..., 4)."""
    vr, vn, r, phase = np.moveaxis(x, -1, 0)
    alpha = np.tan(theta)
    vr_m, vn_m, r_next, t = np_fly(vr, vn, r, alpha, g)
    phase = phase + omega * t + np.pi
    mu = amplitude * (np.sin(phase) - np.sin(phi))
    mu_dot = amplitude * omega * np.cos(phase)
    c, s = np.cos(mu), np.sin(mu)
    kick = (1.0 + e) * r_next * mu_dot / alpha
    vr_new = (c**2 - e * s**2) * vr_m - alpha * (1.0 + e) * s * c * vn_m - kick * alpha * s
    vn_new = (1.0 + e) * s * c / alpha * vr_m - (s**2 - e * c**2) * vn_m + kick * c
    return np.stack([vr_new, vn_new, r_next, phase], axis=-1)


def np_rotational_orbit(theta, e, amplitude, omega=OMEGA, g=G):
    """The (1, 1) orbit, eqs. (54)-(58): (fixed point (..., 4), phase offset, exists)."""
    a2 = np.tan(theta) ** 2
    vn = (1.0 + a2) / a2 * np.pi * g / (2.0 * omega)
    r = (1.0 + a2) / (4.0 * a2) * (np.pi / omega) ** 2 * g
    with np.errstate(divide="ignore", invalid="ignore"):
        arg = np.tan(theta) * (1.0 - e) * vn / ((1.0 + e) * r * amplitude * omega)
    exists = np.abs(arg) <= 1.0
    phi = np.arccos(np.clip(arg, -1.0, 1.0))
    x = np.stack(np.broadcast_arrays(np.zeros_like(vn), vn, r, phi), axis=-1)
    return x, phi, exists


def np_constant_kick_step(x, theta, e, g, kick_right, kick_left, edge):
    """One impact of the wedge with constant edge velocities (the actuated elastic wedge)."""
    vr, vn, r = np.moveaxis(x, -1, 0)
    vr_m, vn_m, r_next, _ = np_fly(vr, vn, r, np.tan(theta), g)
    s_dot = kick_right if edge == 0 else kick_left
    return np.stack([vr_m, e * vn_m + (1.0 + e) * s_dot, r_next], axis=-1)


def np_period_two(theta, tau, vn_left=1.0, g=G, e=1.0):
    """The period-two orbit of Fig. 4, eqs. (20)-(30): (fixed point (..., 3), kicks, exists)."""
    a2 = np.tan(theta) ** 2
    vr_, vl = tau * vn_left, vn_left + 0.0 * tau
    with np.errstate(divide="ignore", invalid="ignore"):
        vrad = a2 / (a2 - 1.0) * (vr_ - vl)
        r = a2 * ((1.0 + a2) ** 2 * vr_ * vl - a2 * (vr_ + vl) ** 2) / (g * (1.0 + a2) * (a2 - 1.0) ** 2)
        dt_r = 2.0 * a2 * (a2 * vr_ - vl) / (g * (a2**2 - 1.0))
        dt_l = 2.0 * a2 * (a2 * vl - vr_) / (g * (a2**2 - 1.0))
    exists = np.isfinite(r + dt_r + dt_l) & (dt_r > 0) & (dt_l > 0) & (r > 0)
    kicks = ((vr_ - e * vl) / (1.0 + e), (vl - e * vr_) / (1.0 + e))
    return np.stack(np.broadcast_arrays(vrad, vr_, r), axis=-1), kicks, exists


def fd_jacobian(f, x, h=1e-6):
    """Central finite-difference Jacobian of ``f`` at every point of ``x`` (..., d)."""
    d = x.shape[-1]
    cols = []
    for i in range(d):
        step = h * np.maximum(1.0, np.abs(x[..., i]))
        xp, xm = x.copy(), x.copy()
        xp[..., i] += step
        xm[..., i] -= step
        cols.append((f(xp) - f(xm)) / (2.0 * step[..., None]))
    return np.stack(cols, axis=-1)


def numpy_rotational_atlas(theta, amplitude, e=0.5):
    t, a = np.meshgrid(theta, amplitude, indexing="ij")
    x, phi, exists = np_rotational_orbit(t, e, a)
    with np.errstate(all="ignore"):
        jac = fd_jacobian(lambda y: np_rotational_step(y, t, e, a, OMEGA, G, phi), x)
    radius = np.full(t.shape, np.nan)
    ok = exists & np.all(np.isfinite(jac), axis=(-2, -1))
    radius[ok] = np.max(np.abs(np.linalg.eigvals(jac[ok])), axis=-1)
    stability = np.where(ok, np.where(radius < 1.0, 0, 2), 3)
    return ok, stability, radius


def numpy_elastic_period_two_atlas(theta, tau):
    t, s = np.meshgrid(theta, tau, indexing="ij")
    x, (kr, kl), exists = np_period_two(t, s)

    def two_impacts(y):
        y = np_constant_kick_step(y, t, 1.0, G, kr, kl, edge=1)  # right -> left
        return np_constant_kick_step(y, t, 1.0, G, kr, kl, edge=0)  # left -> right

    with np.errstate(all="ignore"):
        jac = fd_jacobian(two_impacts, x)
    radius = np.full(t.shape, np.nan)
    ok = exists & np.all(np.isfinite(jac), axis=(-2, -1))
    radius[ok] = np.max(np.abs(np.linalg.eigvals(jac[ok])), axis=-1)
    # Conservative map: marginal when every multiplier is on the unit circle (within the FD error).
    stability = np.where(ok, np.where(radius < 1.0 + 1e-5, 1, 2), 3)
    return ok, stability, radius


# ----------------------------------------------------------------------------------------
# A plain per-point Python loop (math module, one small eigvals per point).
# ----------------------------------------------------------------------------------------


def _py_fly(vr, vn, r, alpha, g):
    a2 = alpha * alpha
    b = (2.0 * vr + (a2 - 1.0) * vn) / (1.0 + a2)
    vn_minus = math.sqrt(b * b + 4.0 * g * r / (1.0 + a2))
    vr_minus = vn - vr - vn_minus
    r_next = r + (vr * vr - vr_minus**2 + a2 * (vn * vn - vn_minus**2)) / (2.0 * g)
    return vr_minus, vn_minus, r_next, (vn_minus + b) / g


def python_rotational_point(theta, e, amplitude, omega=OMEGA, g=G):
    a2 = math.tan(theta) ** 2
    vn = (1.0 + a2) / a2 * math.pi * g / (2.0 * omega)
    r = (1.0 + a2) / (4.0 * a2) * (math.pi / omega) ** 2 * g
    arg = math.tan(theta) * (1.0 - e) * vn / ((1.0 + e) * r * amplitude * omega)
    if abs(arg) > 1.0:
        return False, 3, float("nan")
    phi = math.acos(arg)
    alpha = math.tan(theta)

    def step(x):
        vr, vn_, r_, phase = x
        vr_m, vn_m, r_n, t = _py_fly(vr, vn_, r_, alpha, g)
        phase = phase + omega * t + math.pi
        mu = amplitude * (math.sin(phase) - math.sin(phi))
        mu_dot = amplitude * omega * math.cos(phase)
        c, s = math.cos(mu), math.sin(mu)
        kick = (1.0 + e) * r_n * mu_dot / alpha
        return [(c * c - e * s * s) * vr_m - alpha * (1.0 + e) * s * c * vn_m - kick * alpha * s,
                (1.0 + e) * s * c / alpha * vr_m - (s * s - e * c * c) * vn_m + kick * c, r_n, phase]

    x = [0.0, vn, r, phi]
    jac = np.empty((4, 4))
    for i in range(4):
        h = 1e-6 * max(1.0, abs(x[i]))
        xp, xm = list(x), list(x)
        xp[i] += h
        xm[i] -= h
        fp, fm = step(xp), step(xm)
        for j in range(4):
            jac[j, i] = (fp[j] - fm[j]) / (2.0 * h)
    radius = float(np.max(np.abs(np.linalg.eigvals(jac))))
    return True, (0 if radius < 1.0 else 2), radius


def python_elastic_point(theta, tau, g=G):
    x, (kr, kl), exists = np_period_two(np.float64(theta), np.float64(tau))
    if not bool(exists):
        return False, 3, float("nan")
    alpha = math.tan(theta)

    def step(y, kick):
        vr_m, vn_m, r_n, _ = _py_fly(y[0], y[1], y[2], alpha, g)
        return [vr_m, vn_m + 2.0 * kick, r_n]

    def two(y):
        return step(step(y, float(kl)), float(kr))

    x = [float(v) for v in x]
    jac = np.empty((3, 3))
    for i in range(3):
        h = 1e-6 * max(1.0, abs(x[i]))
        xp, xm = list(x), list(x)
        xp[i] += h
        xm[i] -= h
        fp, fm = two(xp), two(xm)
        for j in range(3):
            jac[j, i] = (fp[j] - fm[j]) / (2.0 * h)
    radius = float(np.max(np.abs(np.linalg.eigvals(jac))))
    return True, (1 if radius < 1.0 + 1e-5 else 2), radius


# ----------------------------------------------------------------------------------------
# wedgejax
# ----------------------------------------------------------------------------------------


def _elastic_point(theta, tau):
    from wedgejax.multipliers import orbit_stability
    from wedgejax.orbits import period_two_tau

    orbit = period_two_tau(theta, tau, 1.0)
    m = orbit_stability(orbit)
    return {"exists": m.stability != 3, "stability": m.stability.astype("int8"), "spectral_radius": m.spectral_radius}


def wedgejax_rotational(theta, amplitude, state):
    from wedgejax.sweep import sweep

    cold = sweep("rotational", 1, 1, theta, 0.5, amplitude, state=state, progress=False)
    warm, cpu = [], []
    for _ in range(3):
        c0 = time.process_time()
        warm.append(sweep("rotational", 1, 1, theta, 0.5, amplitude, state=state, progress=False))
        cpu.append(time.process_time() - c0)
    best = min(warm, key=lambda a: a.run["seconds"])
    return best, cold.run["compile_seconds"], best.run["seconds"], min(cpu)


def wedgejax_elastic(theta, tau):
    from wedgejax.sweep import map_grid

    t0 = time.perf_counter()
    res, first = map_grid(_elastic_point, (theta, tau), progress=False)
    cold = time.perf_counter() - t0
    times = []
    for _ in range(3):
        res, run = map_grid(_elastic_point, (theta, tau), progress=False)
        times.append(run["seconds"])
    return res, first["compile_seconds"], min(times), cold


def _time(f, *args):
    t0 = time.perf_counter()
    out = f(*args)
    return out, time.perf_counter() - t0


def _agreement(cls_a, cls_b, radius, exists):
    """Fraction of points where both say the same, away from |lambda| = 1 (1e-4: the FD error)."""
    away = ~exists | (np.abs(radius - 1.0) > 1e-4)
    return float(np.mean(np.asarray(cls_a)[away] == np.asarray(cls_b)[away]))


def machine() -> str:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    return f"{cpu}, {os.cpu_count()} cores, load average {load[0]:.2f}"


def bench(side: int, sample: int) -> dict:
    import jax

    from wedgejax.multipliers import Stability

    out = {"machine": machine(), "jax": jax.__version__, "devices": [str(d) for d in jax.local_devices()],
           "side": side}
    print(f"# {out['machine']}; jax {jax.__version__} on {out['devices']}")

    # --- rotational (1, 1), 4-D map --------------------------------------------------------
    theta = np.deg2rad(np.linspace(1.0, 89.0, side))
    amplitude = np.deg2rad(np.linspace(0.1, 45.0, side))
    n = side * side
    for state in (False, True):
        atlas, compile_s, run_s, cpu_s = wedgejax_rotational(theta, amplitude, state)
        key = "rotational_wedgejax" + ("_with_state" if state else "")
        out[key] = {"points": n, "compile_s": compile_s, "run_s": run_s, "points_per_s": n / run_s, "cpu_s": cpu_s,
                    "points_per_cpu_s": n / cpu_s}
        # CPU seconds are what a busy shared machine does not inflate: n / cpu_s x cores is the
        # rate of an idle machine whose cores are all busy with the sweep.
        print(f"rotational (1,1) wedgejax{' +state' if state else '       '}: {n} points, compile {compile_s:.2f} s, "
              f"warm {run_s:.3f} s = {n / run_s:.3g} points/s ({n / cpu_s:.3g} points per CPU second)")
    (ok, cls, radius), np_s = _time(numpy_rotational_atlas, theta, amplitude)
    out["rotational_numpy"] = {"points": n, "run_s": np_s, "points_per_s": n / np_s}
    agree = _agreement(atlas.stability[:, 0, :], cls, radius, ok)
    print(f"rotational (1,1) numpy:           {n / np_s:.3g} points/s ({np_s:.2f} s); classes agree on {agree:.5f}")
    rng = np.random.default_rng(0)
    idx = rng.integers(0, n, sample)
    t0 = time.perf_counter()
    loop = [python_rotational_point(theta[i // side], 0.5, amplitude[i % side]) for i in idx]
    py_s = time.perf_counter() - t0
    loop_agree = np.mean([c == int(atlas.stability.reshape(-1)[i]) or abs(r - 1) < 1e-4
                          for (_, c, r), i in zip(loop, idx)])
    out["rotational_python"] = {"points": sample, "run_s": py_s, "points_per_s": sample / py_s}
    print(f"rotational (1,1) python loop:     {sample / py_s:.3g} points/s (sample of {sample}); "
          f"agree {loop_agree:.4f}")
    w = out["rotational_wedgejax"]["points_per_s"]
    out["rotational_ratios"] = {"vs_numpy": w / (n / np_s), "vs_python": w / (sample / py_s)}
    print(f"  wedgejax / numpy = {out['rotational_ratios']['vs_numpy']:.1f}x, "
          f"wedgejax / python = {out['rotational_ratios']['vs_python']:.0f}x; "
          f"stable fraction {np.mean(atlas.stable):.4f}")

    # --- fixed elastic wedge, period two, 3-D map --------------------------------------------
    theta2 = np.deg2rad(np.linspace(1.0, 89.0, side))
    tau = np.linspace(0.05, 20.0, side)
    res, compile_s, run_s, cold_s = wedgejax_elastic(theta2, tau)
    out["elastic_wedgejax"] = {"points": n, "compile_s": compile_s, "run_s": run_s, "points_per_s": n / run_s}
    print(f"elastic period two wedgejax:      {n} points, compile {compile_s:.2f} s, warm {run_s:.3f} s = "
          f"{n / run_s:.3g} points/s")
    (ok2, cls2, radius2), np2_s = _time(numpy_elastic_period_two_atlas, theta2, tau)
    out["elastic_numpy"] = {"points": n, "run_s": np2_s, "points_per_s": n / np2_s}
    agree2 = _agreement(res["stability"], cls2, radius2, ok2)
    print(f"elastic period two numpy:         {n / np2_s:.3g} points/s ({np2_s:.2f} s); classes agree on {agree2:.5f}")
    t0 = time.perf_counter()
    for i in idx:
        python_elastic_point(theta2[i // side], tau[i % side])
    py2_s = time.perf_counter() - t0
    out["elastic_python"] = {"points": sample, "run_s": py2_s, "points_per_s": sample / py2_s}
    print(f"elastic period two python loop:   {sample / py2_s:.3g} points/s (sample of {sample})")
    w2 = out["elastic_wedgejax"]["points_per_s"]
    out["elastic_ratios"] = {"vs_numpy": w2 / (n / np2_s), "vs_python": w2 / (sample / py2_s)}
    print(f"  wedgejax / numpy = {out['elastic_ratios']['vs_numpy']:.1f}x, wedgejax / python = "
          f"{out['elastic_ratios']['vs_python']:.0f}x; marginal fraction "
          f"{np.mean(res['stability'] == Stability.MARGINAL):.4f}")
    out["machine_after"] = machine()
    return out


# ----------------------------------------------------------------------------------------
# Peak memory against grid size, each size in a fresh process.
# ----------------------------------------------------------------------------------------


def _status_kb(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return -1


def child_memory(points: int, cube: bool) -> None:
    import jax

    jax.config.update("jax_enable_x64", True)
    from wedgejax.sweep import sweep

    if cube:
        side = round(points ** (1 / 3))
        axes = (np.deg2rad(np.linspace(1, 89, side)), np.linspace(0, 1, side), np.deg2rad(np.linspace(0.1, 45, side)))
    else:
        side = round(points**0.5)
        axes = (np.deg2rad(np.linspace(1, 89, side)), 0.5, np.deg2rad(np.linspace(0.1, 45, side)))
    before = _status_kb("VmRSS")
    atlas = sweep("rotational", 1, 1, *axes, progress=False)
    compile_s = atlas.run["compile_seconds"]
    seconds = atlas.run["seconds"]  # the sweep itself, after its one compilation
    print(json.dumps({"points": int(atlas.exists.size), "seconds": seconds, "compile_s": compile_s,
                      "state_kept": atlas.state is not None,
                      "rss_before_mb": before / 1024, "peak_mb": _status_kb("VmHWM") / 1024,
                      "result_mb": sum(np.asarray(getattr(atlas, k)).nbytes for k in
                                       ("exists", "reason", "stability", "spectral_radius", "state", "flight_times")
                                       if getattr(atlas, k) is not None) / 2**20,
                      "stable_fraction": float(np.mean(atlas.stable))}))


def memory(sizes, cube=False) -> list:
    rows = []
    for n in sizes:
        cmd = [sys.executable, __file__, "--child-memory", str(int(n))] + (["--cube"] if cube else [])
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
        if proc.returncode != 0:
            print(proc.stderr[-2000:])
            continue
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        rows.append(row)
        print(f"{row['points']:>11} points: peak RSS {row['peak_mb']:8.1f} MB (before the sweep "
              f"{row['rss_before_mb']:.1f} MB; results {row['result_mb']:.1f} MB, state kept: {row['state_kept']}), "
              f"{row['seconds']:.2f} s = {row['points'] / row['seconds']:.3g} points/s after {row['compile_s']:.2f} s "
              "of compilation")
    return rows


def chunk_scan(side: int, chunks) -> dict:
    """Warm points/s of the rotational (1, 1) atlas against the chunk size."""
    from wedgejax.sweep import sweep

    theta = np.deg2rad(np.linspace(1.0, 89.0, side))
    amplitude = np.deg2rad(np.linspace(0.1, 45.0, side))
    rows = {}
    for chunk in chunks:
        chunk = int(chunk)
        first = sweep("rotational", 1, 1, theta, 0.5, amplitude, state=False, chunk_size=chunk, progress=False)
        best = min(sweep("rotational", 1, 1, theta, 0.5, amplitude, state=False, chunk_size=chunk,
                         progress=False).run["seconds"] for _ in range(3))
        rows[chunk] = {"compile_s": first.run["compile_seconds"], "run_s": best, "points_per_s": side * side / best}
        print(f"chunk {chunk:>8}: compile {first.run['compile_seconds']:.2f} s, warm {best:.3f} s = "
              f"{side * side / best:.3g} points/s")
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--side", type=int, default=1000, help="grid side: side x side points (default 1000)")
    ap.add_argument("--sample", type=int, default=2000, help="points timed in the Python loop")
    ap.add_argument("--memory", nargs="*", type=float, help="grid sizes for the peak-memory table")
    ap.add_argument("--huge", action="store_true", help="one 10^8-point (theta, e, A) cube in a fresh process")
    ap.add_argument("--chunks", nargs="*", type=float, help="chunk sizes to compare (rotational atlas, side x side)")
    ap.add_argument("--json", help="also write the numbers here")
    ap.add_argument("--child-memory", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--cube", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child_memory:
        child_memory(args.child_memory, args.cube)
        return
    import jax

    jax.config.update("jax_enable_x64", True)
    out = {}
    if args.memory is not None:
        out["memory"] = memory(args.memory or [1e4, 1e5, 1e6, 1e7])
    if args.huge:
        out["huge"] = memory([1e8], cube=True)
    if args.chunks is not None:
        out["chunks"] = chunk_scan(args.side, args.chunks or [1e4, 3e4, 1e5, 3e5, 1e6])
    if args.memory is None and not args.huge and args.chunks is None:
        out = bench(args.side, args.sample)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
