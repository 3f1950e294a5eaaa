"""Tests of ``wedgejax figures``: every figure builds headless, and its saved data hold the paper's claims.

The figures are made once (``--quick``, into a temporary folder) and the JSON beside each is checked
against what the paper states or against closed forms written out here, independently of the code.
"""

import importlib
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from wedgejax.cli import main

OWN = ("fig3", "fig4", "fig7", "fig8", "fig11", "table1", "band43")


def decode(rows):
    """Run-length decoding of the saved masks ("value*count" tokens), written independently of the package."""
    return np.array([[int(v) for tok in row.split() for v in [tok.split("*")[0]] * int(tok.split("*")[1])]
                     for row in rows])


STABLE, MARGINAL, UNSTABLE, NONE = 0, 1, 2, 3


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    assert main(["figures", "--quick", "--jobs", "1", "--out", str(out), *OWN]) == 0
    return out


def load(made, name):
    return json.loads((made / name).read_text())


def test_every_figure_builds_headless(made):
    import matplotlib

    # Agg is the headless backend the figures select; no display was needed.
    assert matplotlib.get_backend().lower() == "agg"
    for name in ("fig3", "fig4", "fig7", "fig8", "fig11", "band43"):
        png = made / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert png.stat().st_size > 10_000, name
        json.loads((made / f"{name}.json").read_text())
    assert (made / "table1.md").read_text().startswith("# Table I")


def test_worker_processes_write_the_files_of_one_process(made, tmp_path, capfd):
    """``--jobs 2``: two spawned workers make the figures; every data file equals the in-process run's."""
    assert main(["figures", "--quick", "--jobs", "2", "--out", str(tmp_path), "fig4", "table1"]) == 0
    err = capfd.readouterr().err
    assert "2 worker processes" in err and "table1: done in" in err and "fig4: done in" in err
    for name in ("fig4.json", "table1.json", "table1.md"):
        assert (tmp_path / name).read_bytes() == (made / name).read_bytes(), name
    assert (tmp_path / "fig4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_ctrl_c_ends_the_worker_processes(tmp_path):
    """Ctrl-C during ``--jobs 2``: exit status 130, and no worker goes on (a worker catches the interrupt).

    Interrupted while both workers make their first figure (fig7, fig8; on a loaded machine one may
    just finish), neither of the next two is made: a worker left running would take fig11 or band43
    and write its files. The command runs in its own process group, which its spawned workers join;
    the command waits for its workers before it returns, so once it has exited no worker is left in
    the group (multiprocessing's resource tracker may still be ending there: it is not a worker).
    """
    import os
    import signal

    # Ctrl-C raises KeyboardInterrupt as in a terminal (a background shell or a test runner may have
    # it ignored, and the workers inherit the command's setting); its own session and process group.
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "from wedgejax.cli import main; sys.exit(main(sys.argv[1:]))")
    cmd = [sys.executable, "-c", code, "figures", "--quick", "--jobs", "2", "--out", str(tmp_path),
           "fig7", "fig8", "fig11", "band43"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    started = 0
    for line in proc.stderr:  # both workers have begun a figure
        started += line.rstrip().endswith("(quick) ...")
        if started == 2:
            break
    assert started == 2
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "interrupted" in err, err
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(("fig11", "band43"))]
    listing = subprocess.run(["ps", "-A", "-o", "pgid=,args="], capture_output=True, text=True, check=True).stdout
    group = [line.split(None, 1) for line in listing.splitlines() if line.split(None, 1)[0] == str(proc.pid)]
    workers = [args for _, args in group if "spawn_main" in args]  # multiprocessing's spawned children
    if workers:
        os.killpg(proc.pid, signal.SIGKILL)
    assert not workers, f"worker processes still running after the command ended: {workers}"


def test_other_formats(tmp_path):
    assert main(["figures", "--quick", "--format", "svg", "--out", str(tmp_path), "fig4"]) == 0
    assert "<svg" in (tmp_path / "fig4.svg").read_text()[:2000]


def test_fig3_parabolas_end_on_the_other_edge_at_the_maps_position(made):
    data = load(made, "fig3.json")
    for panel in data["panels"]:
        th = math.radians(panel["theta_deg"])
        for j, path in enumerate(panel["paths"]):
            x, y = path["x"][-1], path["y"][-1]
            x0, y0 = path["x"][0], path["y"][0]
            # Flight j starts on the right edge for even j (mirrored: on the left one for odd j).
            start_sign, end_sign = (1, -1) if j % 2 == 0 else (-1, 1)
            # A point s (sin th, cos th) on the right edge satisfies x cos th - y sin th = 0.
            assert abs(start_sign * x0 * math.cos(th) - y0 * math.sin(th)) < 1e-9
            assert abs(end_sign * x * math.cos(th) - y * math.sin(th)) < 1e-9
            # ... at the distance r = R cos(theta) that the map gives for the next impact.
            r_next = panel["states"][j + 1]["r"] * math.cos(th)
            assert abs(math.hypot(x, y) - r_next) < 1e-9
        # The orbit closes: after its flights the state repeats.
        first, last = panel["states"][0], panel["states"][-1]
        for k in ("vr", "vn", "r"):
            assert abs(first[k] - last[k]) < 1e-9 * max(1.0, abs(first[k]))


def test_fig4_period_two_claims(made):
    data = load(made, "fig4.json")
    theta = np.array(data["theta_deg"])
    codes = decode(data["stability_rle"])
    # Proposition 2 / Fig. 4: marginal orbits exist only below 45 deg; none is exponentially stable.
    assert (codes[theta < 45.0] == MARGINAL).any()
    assert not (codes[theta > 45.0] == MARGINAL).any()
    assert not (codes == STABLE).any()
    # At theta = atan(sqrt(sqrt(5) - 2)) ~ 25.9 deg every period-two orbit is unstable.
    assert abs(data["theta_critical_deg"] - 25.9136) < 1e-3
    on_line = data["classes_on_theta_critical"]
    assert on_line["marginal"] == 0 and on_line["unstable"] > 0


def test_fig7a_e0_stable_theta_range(made):
    """Paper: even for e = 0 the (1,1) orbit is stable for theta in [15, 40] deg."""
    data = load(made, "fig7.json")
    panel = next(p for p in data["panels"] if p["panel"] == "a")
    theta = np.array(panel["theta_deg"])
    curve = next(c for c in panel["curves"] if c["e"] == 0.0)
    refined = np.array(curve["refined_stable"], dtype=bool)
    assert refined[(theta >= 15.0) & (theta <= 39.0)].all()
    assert not refined[theta > 40.5].any()
    assert curve["refined_stable_theta_range_deg"][1] >= 38.0
    # Below 15 deg the stable set is a sliver along the minimum amplitude (58), narrower than 1% of A:
    # too thin for the resolution of the paper's plot, which is why its range starts at 15 deg.
    width = np.array(curve["sliver_stable_width_deg"], dtype=float)
    a_min = np.array(curve["minimum_amplitude_deg"], dtype=float)
    low = theta < 15.0
    assert (width[low] < 0.01 * a_min[low]).all()
    # The minimum amplitude drawn dotted is (58) with its arccos argument = 1, written out here.
    expect = np.degrees(2.0 * np.tan(np.radians(theta)) / math.pi)
    assert np.allclose(a_min, expect, rtol=1e-6)


def test_fig8b_unstable_at_e_half_and_stable_only_near_e_07(made):
    data = load(made, "fig8.json")
    e = np.array(data["e"])
    panel = next(p for p in data["panels"] if p["panel"] == "b")
    assert (panel["n"], panel["m"]) == (2, 1)
    codes = decode(panel["stability_rle"])
    i = int(np.argmin(np.abs(e - 0.5)))
    assert abs(e[i] - 0.5) < 1e-12
    assert not (codes[i] == STABLE).any()  # Section VI-B: not stable in the square for e ~ 0.5
    assert (codes[i] != NONE).any()  # ... although the orbit exists there
    lo = panel["stable_e_range"][0]
    assert 0.65 <= lo <= 0.75  # Fig. 11's note: no stability at 45 deg for e smaller than 0.7


def test_fig7_and_fig8_agree_at_45_degrees(made):
    """Paper: the curves of Fig. 7 cross theta = 45 deg in the intervals of Fig. 8(a) and (d)."""
    f7, f8 = load(made, "fig7.json"), load(made, "fig8.json")
    for key7, key8 in (("a", "a"), ("b", "d")):
        p7 = next(p for p in f7["panels"] if p["panel"] == key7)
        p8 = next(p for p in f8["panels"] if p["panel"] == key8)
        assert (p7["n"], p7["m"]) == (p8["n"], p8["m"])
        tol = np.diff(p7["amplitude_deg"])[0] + np.diff(p8["amplitude_deg"])[0]
        for curve in p7["curves"]:
            if curve["e"] == 0.0:
                continue
            a7 = curve["stable_amplitude_range_at_45deg"]
            a8 = p8["stable_amplitude_range_deg_at_e"][f"{curve['e']:g}"]
            assert (a7 is None) == (a8 is None)
            if a7 is not None:
                assert abs(a7[0] - a8[0]) <= tol and abs(a7[1] - a8[1]) <= tol


def test_fig11_experiment_point_and_perturbation_check(made):
    data = load(made, "fig11.json")
    by_e = {p["e"]: p for p in data["panels"]}
    point = by_e[0.5]["experiment"]
    # Section VI-B: the lab's point (43 deg, 7.45 deg) lies in the e = 0.5 stability region.
    assert point["stability"] == "stable" and point["perturbation_decreased"]
    assert abs(point["decay_ratio"] / point["spectral_radius"] - 1.0) < 0.02
    # The e = 0.5 region does not reach theta = 45 deg (Fig. 11 against Fig. 8(b)).
    assert by_e[0.5]["stable_theta_range_deg"][1] < 45.0
    for panel in data["panels"]:
        agreement = panel["agreement"]
        assert agreement["points"] > 20
        assert agreement["same_verdict"] >= 0.9 * agreement["points"]
        assert agreement["median_relative_difference"] < 0.05


def test_table1_ratios(made):
    data = load(made, "table1.json")
    rows = data["rows"]
    assert {(r["n"], r["m"]) for r in rows} == {(n, m) for n in range(1, 6) for m in range(1, n + 1)}
    for r in rows:
        n, m = r["n"], r["m"]
        assert r["exists"]
        # (38): flight times (2m - 1) and (2n - 2m + 1) half drive periods, measured on the map.
        assert abs(r["dt_right_half_periods"] - (2 * m - 1)) < 1e-9
        assert abs(r["dt_left_half_periods"] - (2 * n - 2 * m + 1)) < 1e-9
    # What the paper's Table I prints (n <= 4), lowest terms.
    printed = {(1, 1): "1:1", (2, 1): "1:3", (2, 2): "3:1", (3, 1): "1:5", (3, 2): "1:1", (3, 3): "5:1",
               (4, 2): "3:5", (4, 3): "5:3"}
    got = {(r["n"], r["m"]): r["reduced_ratio"] for r in rows}
    for key, ratio in printed.items():
        assert got[key] == ratio


def test_band43_edges_are_where_the_jacobian_radius_crosses_one(made):
    data = load(made, "band43.json")
    for order in data["orders"]:
        n, s = order["n"], order["slice"]
        e = s["e"]
        gamma = np.array(s["gamma"])
        step = gamma[1] - gamma[0]
        # (43) written out, with Gamma = A omega^2 / g in place of sqrt(2) A omega^2 / g.
        low = n * math.pi * (1 - e) / (1 + e)
        high = math.sqrt(low**2 + 1)
        radius = np.array([np.nan if v is None else v for v in s["ball_spectral_radius"]], dtype=float)
        exists = np.isfinite(radius)
        # The orbit appears at the lower edge (where cos(phi*) = 1) ...
        assert abs(gamma[exists][0] - low) <= step
        # ... is stable in between, where its multipliers are a complex pair of modulus sqrt(det J) =
        # sqrt(e) (the one-impact determinant is e) ...
        assert abs(np.median(radius[exists & (gamma < high)]) - math.sqrt(e)) < 1e-9
        # ... and loses stability where the spectral radius crosses 1: the upper edge (a flip).
        assert len(s["ball_radius_crosses_1_at"]) == 1
        assert abs(s["ball_radius_crosses_1_at"][0] - high) <= step
        inside = exists & (gamma > low + step) & (gamma < high - step)
        assert (radius[inside] < 1.0).all()
        # The square cartoon's (n, 1) orbit is stable on the same band.
        c_lo, c_hi = s["cartoon_stable_gamma_range"]
        assert abs(c_lo - low) <= step and abs(c_hi - high) <= step


def test_unknown_figure_name_gives_one_clear_error(capsys, tmp_path):
    code = main(["figures", "--out", str(tmp_path), "fig3", "fig99"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1
    assert err[0].startswith("wedgejax figures: error: unknown figure 'fig99'")
    for name in OWN:
        assert name in err[0]
    assert not list(tmp_path.iterdir())  # nothing made before the error


def test_a_registered_module_that_does_not_exist_is_not_offered(monkeypatch, capsys, tmp_path):
    figures = importlib.import_module("wedgejax.figures")
    monkeypatch.setitem(figures.FIGURES, "nosuch", "wedgejax.figures.nosuch_module")
    assert "nosuch" not in figures.available()
    assert main(["figures", "--out", str(tmp_path), "nosuch"]) == 2
    assert "not installed" in capsys.readouterr().err


def test_matplotlib_is_not_imported_by_the_core_or_the_parser():
    code = ("import sys, wedgejax; import wedgejax.cli as c; c.build_parser(); "
            "import wedgejax.figures as f; [f.load(n) for n in f.available()]; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_simulation_figures_build_and_back_the_papers_claims(tmp_path):
    """basins and lyapunov build headless; their data agree with the exact Jacobian and the paper."""
    import numpy as np

    import wedgejax

    assert main(["figures", "--quick", "--jobs", "1", "--out", str(tmp_path), "basins", "lyapunov"]) == 0
    for name in ("basins", "lyapunov"):
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    comparison = json.loads((tmp_path / "basins.json").read_text())["comparison"]
    # Section VI-B: at the same R* the period-two basin is smaller and narrower in the initial phase.
    assert comparison["area_ratio_rad"] < 1.0 and comparison["phase_width_ratio_rad"] < 1.0
    data = json.loads((tmp_path / "lyapunov.json").read_text())
    e = float(data["e"])
    checked = 0
    for panel in data["panels"]:
        exponent = np.array(panel["exponent"], dtype=float)
        # The file's prediction (log spectral radius per impact) is given on stable points only.
        stable = np.isfinite(np.array(panel["predicted_stable"], dtype=float))
        for i, j in list(zip(*np.nonzero(stable & np.isfinite(exponent))))[:4]:
            theta, amp = panel["theta_deg"][i], panel["amplitude_deg"][j]
            a = wedgejax.analyse("rotational", int(panel["n"]), int(panel["m"]), math.radians(theta), e,
                                 math.radians(amp))
            assert int(a.stability) == STABLE
            log_radius = math.log(float(a.spectral_radius))
            assert exponent[i, j] * int(panel["period"]) == pytest.approx(log_radius, abs=5e-3)
            checked += 1
    assert checked >= 4


def test_compile_clock_counts_the_xla_compilations_of_this_process():
    """The timing table's ``compile`` column: the clock adds what JAX reports for each compilation.

    The reference is a listener of our own on the same JAX event; a cached call adds nothing.
    """
    import jax
    import jax.numpy as jnp

    from wedgejax.figures.cli import _compile_clock

    clock = _compile_clock()
    reported = []

    def listen(event, duration, **_):
        if event == "/jax/core/compile/backend_compile_duration":
            reported.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        unique = float(np.random.default_rng().integers(1, 2**40)) + 0.5  # a program no earlier run compiled
        f = jax.jit(lambda x: jnp.sin(x) * unique + jnp.cos(x) ** 2)
        x = jnp.linspace(0.0, 1.0, 37)
        c0, before = clock[0], len(reported)
        jax.block_until_ready(f(x))
        new = reported[before:]
        assert len(new) >= 1 and clock[0] - c0 == pytest.approx(sum(new), rel=1e-12)
        c1, count = clock[0], len(reported)
        jax.block_until_ready(f(x))  # compiled already: no new compilation
        assert clock[0] == c1 and len(reported) == count
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)


def test_timing_table_has_a_compile_column_from_the_compile_clock(tmp_path, monkeypatch):
    """The table's columns, and its compile column is what the clock added while each figure was made.

    The clock is replaced by one that a stub of the figure advances by a known amount, so that no
    measured time is compared (the clock itself is checked against JAX's events above).
    """
    import io
    import types

    from wedgejax.figures import cli

    clock = [0.0]
    added = {"table1": 1.5, "fig4": 3.7}

    def load(name):
        def make(out_dir, quick, fmt):
            clock[0] += added[name]
            return [out_dir / f"{name}.png", out_dir / f"{name}.json"]

        return types.SimpleNamespace(make=make, TITLE=name)

    monkeypatch.setattr(cli, "_compile_clock", lambda: clock)
    monkeypatch.setattr(cli, "load", load)
    stream = io.StringIO()
    cli.run(["table1", "fig4"], str(tmp_path), True, "png", stream=stream, jobs=1)
    table = stream.getvalue().split("timings (quick):\n")[1].splitlines()
    assert table[0].split() == ["figure", "seconds", "compile", "files"]
    rows = {r.split()[0]: r.split()[1:] for r in table[1:]}
    assert set(rows) == {"table1", "fig4", "total"}
    for name in ("table1", "fig4"):
        assert rows[name][1] == f"{added[name]:.1f}" and int(rows[name][2]) == 2
    assert int(rows["total"][-1]) == 4
