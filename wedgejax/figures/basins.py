"""Basins of attraction of the period-one (1, 1) and period-two (2, 1) orbits at the same impact position.

Section VI-B of the paper: "The basins of attraction of the period-two orbits are much smaller than
the period-one ones. A period-two orbit will be stabilized with a faster vibration frequency than a
period-one orbit with an equivalent steady-state impact position (compare the omega obtained from
(51) and (57) for similar values of R*). The period-two orbits are, therefore, more sensitive to the
phase initial condition."

Both orbits are taken at the experiment's geometry (theta = 43 deg, e = 0.5) on Wiper's inclined table
(g = 9.81 sin 15 deg, Section VI-A) with the drive frequency of each chosen so that the steady impact
position is the experiments' R* = 0.7 m: (57) for the (1, 1) orbit, (51) with the solved rho for the
(2, 1) orbit. The (2, 1) amplitude is the experiment's 7.45 deg; the (1, 1) amplitude is the middle of
its stable range at theta = 43 deg. Starts are launches from the right edge with the orbit's state
except for the launch time (a phase offset, shown in milliseconds at each orbit's own frequency) and
the normal launch velocity (relative offset); each is labelled by :func:`wedgejax.basins.classify`.
A table over several amplitudes (not in ``--quick`` mode), and one-dimensional widths through the
orbit along each coordinate, quantify the claim (written to ``basins.json`` and ``basins.csv``;
docs/simulation.md quotes them).
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from . import _common

TITLE = "Basins: period-one (1,1) vs period-two (2,1) orbits at the same impact position R* (Section VI-B)"

THETA_DEG = 43.0
E = 0.5
G_TABLE = 9.81 * math.sin(math.radians(15.0))  # Wiper's air table inclined at 15 deg (Section VI-A)
R_STAR = 0.7  # m, the experiments' steady impact position (Section VI-A)
ORBITS = {  # (n, m): (amplitude of the main panel [deg], amplitudes of the table [deg])
    (1, 1): (15.0, (13.0, 15.0, 17.0)),
    (2, 1): (7.45, (7.45, 7.7, 8.0)),
}
PHASE_SPAN = math.pi  # phase offsets in [-pi, pi]
VELOCITY_SPAN = 0.2  # relative normal-velocity offsets in [-0.2, 0.2]
IMPACTS = 400
ZOOM_MS = 300.0  # launch-time window drawn (the data cover the whole +-pi phase scan)
COLOURS = ("#2ca02c", "#98df8a", "#1f77b4", "#9467bd", "#c5b0d5", "#ff7f0e", "#e0e0e0")


def matched_orbit(n: int, m: int, amplitude_deg: float, r_star: float = R_STAR, g: float = G_TABLE):
    """Return ``(orbit, omega)``: the rotational (n, m) orbit with ``omega`` chosen so that ``R* = r_star``.

    ``R*`` scales as ``g / omega^2`` at fixed ``rho`` ((51), (57)), and ``rho`` does not depend on
    ``omega`` (the drive frequency only rescales time, Section V), so one evaluation at 2 pi fixes it.
    """
    import jax

    from wedgejax.orbits import rotational_orbit

    build = jax.jit(rotational_orbit, static_argnums=(0, 1))  # the rho solve, compiled once
    theta, amplitude = math.radians(THETA_DEG), math.radians(amplitude_deg)
    ref = build(n, m, theta, E, amplitude, 2.0 * math.pi, g)
    omega = 2.0 * math.pi * math.sqrt(float(ref.state.r) / r_star)
    return build(n, m, theta, E, amplitude, omega, g), omega


WIDTH_SPANS = {"vr": 0.5, "vn": 0.5, "r": 0.5, "phase": math.pi}  # the 1-D scans' half-widths


def basin_and_widths(orbit, phases, velocities, count: int, impacts: int = IMPACTS):
    """Return the grid's :class:`wedgejax.basins.Basins` (velocity x phase) and the 1-D widths, classified together.

    The grid is the (relative velocity x phase) slice through ``orbit``. The widths are those of the
    target's basin along each coordinate through the orbit (1-D scans of ``count`` starts): offsets
    of ``vr``/``vn`` relative to ``|V_n*|``, of ``r`` relative to ``R*``, of the phase in radians;
    each the connected interval around the orbit (:func:`wedgejax.basins.connected_width`). All
    starts go through one call of :func:`wedgejax.basins.classify` (each start is classified on its
    own, so the batch changes no label): one compiled program per orbit instead of two.
    """
    import jax
    import jax.numpy as jnp

    from wedgejax.basins import Label, classify, connected_width, slice_starts
    from wedgejax.params import State

    grid = slice_starts(orbit, "vn", velocities, "phase", phases)
    shape = np.shape(grid.vn)
    parts, offsets = [jax.tree.map(jnp.ravel, grid)], {}
    for name, span in WIDTH_SPANS.items():
        offsets[name] = np.linspace(-span, span, count)
        unit = {"vr": orbit.state.vn, "vn": orbit.state.vn, "r": orbit.state.r, "phase": 1.0}[name]
        leaves = {k: jnp.broadcast_to(v, (count,)) for k, v in orbit.state._asdict().items()}
        leaves[name] = leaves[name] + jnp.asarray(offsets[name]) * unit
        parts.append(State(**leaves))
    starts = jax.tree.map(lambda *xs: jnp.concatenate(xs), *parts)
    result = classify(starts, orbit, impacts=impacts)
    size = int(np.prod(shape))
    basins = jax.tree.map(lambda x: x[:size].reshape(shape + x.shape[1:]), result)
    label = np.asarray(result.label)[size:].reshape(len(WIDTH_SPANS), count)
    widths = {name: connected_width(label[i] == Label.TARGET, offsets[name]) for i, name in enumerate(WIDTH_SPANS)}
    return basins, widths


def plot_basin(out, label, xs, ys, x_name: str, y_name: str, relative: bool = True, title: str = "",
               x_scale: float = 1.0, x_label: str | None = None) -> pathlib.Path:
    """Write a labelled basin image (``label[j, i]`` over ``ys[j]``, ``xs[i]``) to ``out`` and return the path.

    Used by ``wedgejax basins --out FILE.png``. ``x_scale`` multiplies the x offsets for display
    (e.g. phase to milliseconds).
    """
    plt = _common.pyplot()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from wedgejax.basins import LABELS

    out = pathlib.Path(out)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    _draw(ax, np.asarray(label), np.asarray(xs) * x_scale, np.asarray(ys), ListedColormap(COLOURS))
    units = {"vr": "$|V_n^*|$" if relative else "m/s", "vn": "$|V_n^*|$" if relative else "m/s",
             "r": "$R^*$" if relative else "m", "phase": "rad"}
    ax.set_xlabel(x_label or f"offset of {x_name} [{units[x_name]}]")
    ax.set_ylabel(f"offset of {y_name} [{units[y_name]}]")
    ax.set_title(title, fontsize=9)
    present = sorted(set(np.asarray(label).ravel().tolist()))
    ax.legend(handles=[Patch(color=COLOURS[c], label=LABELS[c].replace("_", " ")) for c in present],
              loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return out


def _draw(ax, label, xs, ys, cmap):
    dx = (xs[-1] - xs[0]) / max(len(xs) - 1, 1) / 2
    dy = (ys[-1] - ys[0]) / max(len(ys) - 1, 1) / 2
    ax.imshow(label, origin="lower", aspect="auto", interpolation="nearest", cmap=cmap, vmin=-0.5,
              vmax=len(COLOURS) - 0.5, extent=(xs[0] - dx, xs[-1] + dx, ys[0] - dy, ys[-1] + dy))
    ax.plot([0.0], [0.0], "+", color="k", ms=9, mew=1.5)


def compute(quick: bool) -> dict:
    """Return the data of the figure: main grids, the amplitude table and the 1-D widths."""
    from wedgejax.basins import Label, connected_width, fractions
    from wedgejax.orbits import rotational_period_one_closed_form, steady_state

    _common.ensure_x64()
    nx, ny, nline = (91, 41, 241) if quick else (361, 161, 1201)
    phases = np.linspace(-PHASE_SPAN, PHASE_SPAN, nx)
    velocities = np.linspace(-VELOCITY_SPAN, VELOCITY_SPAN, ny)
    data = {"theta_deg": THETA_DEG, "e": E, "g_m_per_s2": G_TABLE, "r_star_m": R_STAR, "impacts": IMPACTS,
            "phase_offsets_rad": phases, "velocity_offsets_relative": velocities,
            "labels": {str(int(c)): c.name.lower() for c in Label}, "orbits": []}

    def amplitudes(main_amp, table_amps):
        return (main_amp,) if quick else (main_amp,) + tuple(a for a in table_amps if a != main_amp)

    steps = _common.Steps("basins", sum(len(amplitudes(*v)) for v in ORBITS.values()))
    for (n, m), (main_amp, table_amps) in ORBITS.items():
        entry = {"n": n, "m": m, "period": 1 if n == 2 * m - 1 else 2, "table": []}
        for amp in amplitudes(main_amp, table_amps):
            what = f"({n}, {m}) basin at A = {amp:g} deg on {nx} x {ny} launches"
            orbit, omega = matched_orbit(n, m, amp)
            if not bool(orbit.exists):
                entry["table"].append({"amplitude_deg": amp, "exists": False})
                steps.step(what + ": no orbit")
                continue
            theta = math.radians(THETA_DEG)
            if n == 2 * m - 1:  # check omega against the closed form (57)
                r_closed = float(rotational_period_one_closed_form(m, theta, omega, G_TABLE).r)
                rho = 1.0
            else:  # (51) with the orbit's rho, recovered from its first flight time (44)
                rho = float(orbit.flight_times[0]) * omega / ((2 * m - 1) * math.pi)
                r_closed = float(steady_state(n, m, rho, theta, omega, G_TABLE).r)
            result, w = basin_and_widths(orbit, phases, velocities, nline)
            label = np.asarray(result.label)
            target = label == Label.TARGET
            i0, j0 = np.argmin(np.abs(phases)), np.argmin(np.abs(velocities))
            frac = fractions(result)
            row = {
                "amplitude_deg": amp, "exists": True, "omega_rad_per_s": omega, "drive_period_s": 2 * math.pi / omega,
                "rho": rho, "r_star_m": float(orbit.state.r), "r_star_closed_form_m": r_closed,
                "vn_star_m_per_s": float(orbit.state.vn), "vr_star_m_per_s": float(orbit.state.vr),
                "phase_star_rad": float(orbit.state.phase),
                "fractions": frac,
                "target_area_fraction": float(target.mean()),
                "target_area_rad_times_relative_velocity": float(target.mean()) * 2 * PHASE_SPAN * 2 * VELOCITY_SPAN,
                "target_area_ms_times_relative_velocity": float(target.mean()) * 2 * PHASE_SPAN / omega * 1e3
                * 2 * VELOCITY_SPAN,
                "phase_width_rad": w["phase"], "phase_width_ms": w["phase"] / omega * 1e3,
                "grid_phase_width_rad": connected_width(target[j0], phases),
                "grid_velocity_width_relative": connected_width(target[:, i0], velocities),
                "widths_relative": w,
                "vn_width_m_per_s": w["vn"] * float(orbit.state.vn),
                "r_width_m": w["r"] * float(orbit.state.r),
            }
            entry["table"].append(row)
            if amp == main_amp:
                entry["main"] = dict(row, label_rle=_common.encode_rows(label),
                                     label_rle_layout="one row per velocity offset, value*count runs along the phase")
                entry["_label"] = label
            steps.step(what)
        data["orbits"].append(entry)
    one, two = (o["main"] for o in data["orbits"])
    data["comparison"] = {
        "omega_ratio_period_two_over_one": two["omega_rad_per_s"] / one["omega_rad_per_s"],
        "omega_ratio_closed_form_sqrt_rho_4_minus_rho": math.sqrt(two["rho"] * (4 - two["rho"])),
        "area_ratio_rad": (two["target_area_rad_times_relative_velocity"]
                           / one["target_area_rad_times_relative_velocity"]),
        "area_ratio_ms": two["target_area_ms_times_relative_velocity"] / one["target_area_ms_times_relative_velocity"],
        "phase_width_ratio_rad": two["phase_width_rad"] / one["phase_width_rad"],
        "phase_width_ratio_ms": two["phase_width_ms"] / one["phase_width_ms"],
        "vn_width_ratio_relative": two["widths_relative"]["vn"] / one["widths_relative"]["vn"],
    }
    if not quick:  # the largest basin of each orbit over the amplitudes of the table
        best = [max(r["target_area_ms_times_relative_velocity"] for r in o["table"] if r.get("exists"))
                for o in data["orbits"]]
        data["comparison"]["best_area_ratio_ms_over_table"] = best[1] / best[0]
    return data


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Draw the two basins side by side (launch-time offset in ms x relative velocity) and save the data."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from wedgejax.basins import LABELS

    data = compute(quick)
    plt = _common.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.4))
    cmap = ListedColormap(COLOURS)
    present = set()
    phases = np.asarray(data["phase_offsets_rad"])
    velocities = np.asarray(data["velocity_offsets_relative"])
    for ax, entry in zip(axes, data["orbits"]):
        main = entry["main"]
        label = entry.pop("_label")
        present |= set(label.ravel().tolist())
        ms = phases / main["omega_rad_per_s"] * 1e3
        _draw(ax, label, ms, velocities * 100, cmap)
        omega = main["omega_rad_per_s"]
        ax.set_xlabel(rf"launch-time offset [ms]  (phase offset / $\omega$, $\omega$ = {omega:.3g} rad/s)")
        ax.set_ylabel(r"normal launch velocity offset [% of $|V_n^*|$]")
        kind = "period-one" if entry["period"] == 1 else "period-two"
        ax.set_title(f"$(n, m)$ = ({entry['n']}, {entry['m']}) {kind}, $A$ = {main['amplitude_deg']:g}°: target "
                     f"{100 * main['target_area_fraction']:.1f} % of the box,\nphase width "
                     f"{main['phase_width_rad']:.3f} rad = {main['phase_width_ms']:.0f} ms", fontsize=9)
    # Zoom on the basins: both scans reach +-pi in phase (+-716 ms and +-394 ms), all of it beyond
    # +-300 ms "escaped".
    for ax in axes:
        ax.set_xlim(-ZOOM_MS, ZOOM_MS)
    axes[1].legend(handles=[Patch(color=COLOURS[c], label=LABELS[c].replace("_", " ")) for c in sorted(present)],
                   loc="upper right", fontsize=7)
    fig.suptitle(f"Basins of attraction at $R^*$ = {R_STAR} m ($\\theta$ = {THETA_DEG:g}°, $e$ = {E:g}, "
                 f"$g$ = {G_TABLE:.3g} m/s²): the period-two basin is "
                 f"{1 / data['comparison']['area_ratio_ms']:.1f}× smaller in launch time × velocity", fontsize=10)
    fig.tight_layout()
    paths = [_common.save_figure(fig, out_dir, "basins", fmt), _common.save_json(data, out_dir, "basins.json", 7)]
    rows = [(o["n"], o["m"], r) for o in data["orbits"] for r in o["table"] if r.get("exists")]
    paths.append(_common.save_csv(
        out_dir, "basins.csv",
        ["n", "m", "amplitude_deg", "omega_rad_per_s", "rho", "r_star_m", "target_area_fraction",
         "phase_width_rad", "phase_width_ms", "vn_width_relative", "vr_width_relative", "r_width_relative"],
        [[n for n, _, _ in rows], [m for _, m, _ in rows], [r["amplitude_deg"] for *_, r in rows],
         [r["omega_rad_per_s"] for *_, r in rows], [r["rho"] for *_, r in rows], [r["r_star_m"] for *_, r in rows],
         [r["target_area_fraction"] for *_, r in rows], [r["phase_width_rad"] for *_, r in rows],
         [r["phase_width_ms"] for *_, r in rows], [r["widths_relative"]["vn"] for *_, r in rows],
         [r["widths_relative"]["vr"] for *_, r in rows], [r["widths_relative"]["r"] for *_, r in rows]]))
    return paths
