"""The stability explorer, headless: synthesised mouse and key events on an Agg canvas.

Checked against independent results: the orbit that ``wedgejax orbit`` prints and the geometry of
its parabola (it must land on the other edge), a fresh ``wedgejax.sweep.sweep`` of the zoomed
window, the minimum amplitude (58) in closed form, the Newton-located typed boundaries of
``wedgejax.boundary.find_boundaries``, and the files an export writes read back.
"""

import argparse
import csv
import json

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backend_bases import KeyEvent, MouseEvent  # noqa: E402

from wedgejax import explore as ex  # noqa: E402

DEG = np.pi / 180
RES = 40  # one atlas size for the whole module: one compilation
WINDOW = ((20.0, 60.0), (1.0, 30.0))


def click(explorer, ax, x, y, button=1):
    """Press and release the mouse at data point (x, y) of ``ax``, as a backend would."""
    canvas = explorer.fig.canvas
    px, py = ax.transData.transform((x, y))
    for name in ("button_press_event", "button_release_event"):
        canvas.callbacks.process(name, MouseEvent(name, canvas, px, py, button=button))


def scroll(explorer, x, y, step):
    canvas = explorer.fig.canvas
    px, py = explorer.ax_atlas.transData.transform((x, y))
    canvas.callbacks.process("scroll_event", MouseEvent("scroll_event", canvas, px, py, step=step,
                                                        button="up" if step > 0 else "down"))


def key(explorer, name):
    canvas = explorer.fig.canvas
    canvas.callbacks.process("key_press_event", KeyEvent("key_press_event", canvas, name, 10, 10))


@pytest.fixture(scope="module")
def observations_file(tmp_path_factory):
    """Tested conditions in the CSV form: two stable and one unstable point at 43 deg, one at 35 deg."""
    path = tmp_path_factory.mktemp("obs") / "observed.csv"
    path.write_text("theta_deg,amplitude_deg,stable\n43,12,1\n43,16,1\n43,25,0\n35,20,unstable\n")
    return path


@pytest.fixture(scope="module")
def explorer(observations_file, tmp_path_factory):
    e = ex.Explorer("rotational", 1, 1, 0.5, theta=WINDOW[0], amplitude=WINDOW[1], resolution=RES,
                    observations=observations_file, threaded=False,
                    export_dir=tmp_path_factory.mktemp("export"))
    yield e
    e.close()


def test_opening_view_is_the_atlas_and_its_most_robust_orbit(explorer):
    a = explorer.atlas
    assert a.stability.shape == (RES, RES)
    assert a.theta[0] == WINDOW[0][0] and a.theta[-1] == WINDOW[0][1]
    assert explorer._progress == (RES * RES, RES * RES)  # the batch evaluator reported its chunks
    # The opening orbit is the point of least spectral radius in the atlas.
    rho = np.where(a.exists, a.spectral_radius, np.inf)
    i, j = np.unravel_index(np.argmin(rho), rho.shape)
    assert explorer.selected == (a.theta[i], a.amplitude[j])
    assert explorer.orbit.spectral_radius == pytest.approx(rho[i, j], rel=1e-10)


def test_click_draws_the_orbit_that_wedgejax_orbit_prints(explorer, capsys):
    from wedgejax.cli import main

    theta, amp = 43.0, 15.0  # inside the stable set of (1, 1) at e = 0.5 (A in ~[12.5, 18] deg)
    click(explorer, explorer.ax_atlas, theta, amp)
    p = explorer.orbit
    assert p.point["theta_deg"] == pytest.approx(theta, abs=1e-9) and p.point["amplitude"] == pytest.approx(amp)
    assert main(["orbit", "--model", "rotational", "--n", "1", "--m", "1", "--theta", repr(p.point["theta_deg"]),
                 "--e", "0.5", "--amplitude", repr(p.point["amplitude"]), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert p.stability == report["stability"] == "stable"
    assert p.spectral_radius == pytest.approx(report["spectral_radius"], rel=1e-12)
    want = np.sort_complex([complex(re, im) for re, im in report["multipliers"]])
    assert np.allclose(np.sort_complex(p.multipliers), want, atol=1e-12)
    # The multipliers drawn on the unit circle are those.
    drawn = [line for line in explorer.ax_mult.lines if line.get_marker() == "o"][0]
    assert np.allclose(np.sort_complex(drawn.get_xdata() + 1j * drawn.get_ydata()), want, atol=1e-12)
    # The drawn flight leaves the right edge at r = R cos(theta) (Section II) and, by the geometry of
    # the parabola, lands on the left edge at the same R (a period-one orbit of the mirrored map).
    th, r = theta * DEG, report["state"]["r"] * np.cos(theta * DEG)
    line = [ln for ln in explorer.ax_orbit.lines if ln.get_color() == "#1f77b4" and ln.get_linestyle() == "-"][0]
    x, y = line.get_xdata(), line.get_ydata()
    assert (x[0], y[0]) == pytest.approx((r * np.sin(th), r * np.cos(th)), abs=1e-12)
    assert (x[-1], y[-1]) == pytest.approx((-r * np.sin(th), r * np.cos(th)), abs=1e-9)
    # The decay of a perturbation follows rho^k: the slope of its logarithm after the transient.
    k = np.arange(1, p.decay.size + 1)
    late = k > p.decay.size // 4
    slope = np.polyfit(k[late], np.log(p.decay[late]), 1)[0]
    assert np.exp(slope) == pytest.approx(report["spectral_radius"], rel=0.05)


def test_a_second_click_compiles_nothing(explorer):
    from wedgejax.simulate import positions_at, simulate

    compiled = (ex._analyse_compiled(), ex._decay_compiled(), simulate, positions_at)
    before = [f._cache_size() for f in compiled]
    click(explorer, explorer.ax_atlas, 40.0, 11.0)
    assert explorer.orbit.point["theta_deg"] == pytest.approx(40.0)
    assert [f._cache_size() for f in compiled] == before


def test_observation_files_in_every_accepted_form(tmp_path):
    want = [(30.0, 7.04, 8.17), (43.0, 12.5, 18.0)]
    text = ex.read_observations("30:7.04:8.17, 43:12.5:18")
    (tmp_path / "obs.json").write_text(json.dumps([{"theta_deg": t, "interval": [lo, hi]} for t, lo, hi in want]
                                                  + [{"theta_deg": 50, "amplitude_deg": 20, "stable": False}]))
    js = ex.read_observations(tmp_path / "obs.json")
    (tmp_path / "obs.csv").write_text("theta_deg,low,high\n30,7.04,8.17\n43,12.5,18\n")
    table = ex.read_observations(tmp_path / "obs.csv")
    for obs in (text, js, table):
        assert obs.intervals == want and obs.for_calibration() == want
    assert js.points.tolist() == [[50.0, 20.0]] and js.stable.tolist() == [False]
    linear = tmp_path / "linear.csv"
    linear.write_text("theta_deg,amplitude_m,stable\n45,0.2,yes\n45,0.3,true\n45,0.5,0\n")
    obs = ex.read_observations(linear, "linear")
    assert obs.stable.tolist() == [True, True, False] and obs.for_calibration() == [(45.0, 0.2, 0.3)]
    for bad in ("30:8:7", "30:7", str(tmp_path / "linear.csv")):
        with pytest.raises(ValueError):
            ex.read_observations(bad)  # LOW > HIGH; not THETA:LOW:HIGH; no amplitude_deg column


def compilations() -> int:
    """Return how many atlas programs the sweep engine has compiled so far (its executable cache's misses)."""
    from wedgejax.sweep import engine

    return engine._executable.cache_info().misses


def test_zoom_recomputes_the_atlas_as_a_fresh_sweep_without_recompiling(explorer):
    from wedgejax.sweep import sweep

    before = compilations()
    scroll(explorer, 45.0, 12.0, step=2)  # zoom in by 1.5^2 about the cursor
    a = explorer.atlas
    x0, x1 = explorer.ax_atlas.get_xlim()
    assert (a.theta[0], a.theta[-1]) == pytest.approx((x0, x1)) and x1 - x0 == pytest.approx(40.0 / 2.25)
    assert a.stability.shape == (RES, RES)  # the same resolution: a finer grid, not larger pixels
    assert compilations() == before  # the compiled atlas was reused
    fresh = sweep("rotational", 1, 1, a.theta * DEG, 0.5, a.amplitude * DEG, state=False)
    assert np.array_equal(a.stability, fresh.stability[:, 0, :])
    assert np.allclose(a.spectral_radius, fresh.spectral_radius[:, 0, :], rtol=1e-12, equal_nan=True)
    # The toolbar's zoom: drag a rectangle; on release the atlas is recomputed on it.
    from matplotlib.backend_bases import NavigationToolbar2

    canvas, ax = explorer.fig.canvas, explorer.ax_atlas
    before = compilations()
    toolbar = NavigationToolbar2(canvas)
    toolbar.zoom()
    corners = [ax.transData.transform(p) for p in ((40.0, 10.0), (46.0, 16.0))]
    for name, (px, py) in zip(("button_press_event", "motion_notify_event", "button_release_event"),
                              (corners[0], corners[1], corners[1])):
        held = {"buttons": {1}} if name == "motion_notify_event" else {}
        canvas.callbacks.process(name, MouseEvent(name, canvas, px, py, button=1, **held))
    toolbar.zoom()  # off again
    canvas.toolbar = None
    a = explorer.atlas
    assert (a.theta[0], a.theta[-1], a.amplitude[0], a.amplitude[-1]) == (*ax.get_xlim(), *ax.get_ylim())
    assert a.theta[[0, -1]] == pytest.approx([40.0, 46.0], abs=0.1)  # to the pixel
    assert a.amplitude[[0, -1]] == pytest.approx([10.0, 16.0], abs=0.1)
    assert compilations() == before
    key(explorer, "h")
    assert explorer.atlas.view.theta == WINDOW[0]


def test_the_e_slider_moves_the_existence_edge_to_the_minimum_amplitude(explorer):
    from wedgejax.orbits import rotational_minimum_amplitude

    ax = explorer.ax_slider
    before = compilations()
    click(explorer, ax, 0.7, 0.5)  # the slider's data coordinates are e
    a = explorer.atlas
    assert explorer.view.e == pytest.approx(0.7) and a.view.e == pytest.approx(0.7)
    assert compilations() == before  # a new e is a new argument, not a new program
    a_min = np.rad2deg(np.asarray(rotational_minimum_amplitude(1, a.theta[:, None] * DEG, 0.7)))
    clear = np.abs(a.amplitude[None, :] - a_min) > 1e-9 * a_min
    assert np.array_equal(a.exists[clear], (a.amplitude[None, :] >= a_min)[clear])
    assert "e = 0.7" in explorer.ax_atlas.get_title().replace("$", "")
    click(explorer, ax, 0.5, 0.5)
    assert explorer.atlas.view.e == pytest.approx(0.5)


def test_typed_boundaries_say_how_the_multipliers_leave_the_circle(explorer):
    import jax

    import wedgejax as wj

    a = explorer.atlas
    pieces = ex.typed_boundaries(a)
    assert {p["type"] for p in pieces} >= {"existence", "flip", "neimark-sacker"}
    # Each vertex lies halfway between two grid points; their roots (not the margins the types come from)
    # must show the crossing: a real multiplier beyond -1 (flip), beyond +1 (fold), a complex pair
    # outside the circle (Neimark-Sacker), or an orbit on one side only (existence).
    pairs, types = [], []
    th, amp = a.theta, a.amplitude
    for p in pieces:
        for x, y in p["points"][1:-1]:
            fi, fj = (x - th[0]) / (th[1] - th[0]), (y - amp[0]) / (amp[1] - amp[0])
            if abs(fi - round(fi)) > abs(fj - round(fj)):
                i, j = int(np.floor(fi)), int(round(fj))
                pairs.append(((i, j), (i + 1, j)))
            else:
                i, j = int(round(fi)), int(np.floor(fj))
                pairs.append(((i, j), (i, j + 1)))
            types.append(p["type"])
    ends = np.array(pairs).reshape(-1, 2)
    roots = jax.jit(jax.vmap(lambda t, A: wj.analyse("rotational", 1, 1, t, 0.5, A).multipliers))(
        th[ends[:, 0]] * DEG, amp[ends[:, 1]] * DEG)
    roots = np.asarray(roots).reshape(len(pairs), 2, -1)
    exists = a.exists[ends[:, 0], ends[:, 1]].reshape(-1, 2)
    for kind, z, ok in zip(types, roots, exists):
        if kind == "existence":
            assert ok[0] != ok[1]
            continue
        assert ok.all()
        side = np.argmax(np.max(np.abs(z), axis=1))
        inside, out = z[1 - side], z[side]
        assert np.all(np.abs(inside) < 1)  # the stable side
        real = np.abs(out.imag) < 1e-9
        crossed = {"flip": real & (out.real < -1), "fold": real & (out.real > 1),
                   "neimark-sacker": ~real & (np.abs(out) > 1)}[kind]
        assert np.any(crossed), (kind, out)


def test_export_writes_the_view_and_its_data(explorer):
    from wedgejax.figures._common import decode_rows

    key(explorer, "x")
    out = explorer.export_dir
    pngs = sorted(out.glob("explore-rotational-1-1-*.png"))
    assert pngs
    stem = pngs[-1].with_suffix("")
    image = matplotlib.image.imread(pngs[-1])
    assert image.shape[0] > 300 and image.shape[1] > 600
    data = json.loads(stem.with_suffix(".json").read_text())
    a = explorer.atlas
    assert np.array_equal(decode_rows(data["atlas"]["stability_rows"]), a.stability)
    assert data["orbit"]["spectral_radius"] == pytest.approx(explorer.orbit.spectral_radius, rel=1e-9)
    assert {b["type"] for b in data["boundaries"]} <= set(ex.BOUNDARY_COLOURS)
    with stem.with_suffix(".csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == RES * RES
    assert float(rows[-1]["theta_deg"]) == pytest.approx(a.theta[-1], rel=1e-11)
    assert int(rows[-1]["stability"]) == a.stability[-1, -1]


def test_observations_are_drawn_and_calibrate_moves_e(explorer, monkeypatch):
    from wedgejax import optimise

    stable = [ln for ln in explorer.obs_artists if ln.get_marker() == "o"][0]
    unstable = [ln for ln in explorer.obs_artists if ln.get_marker() == "x"][0]
    assert list(zip(stable.get_xdata(), stable.get_ydata())) == [(43, 12), (43, 16)]
    assert list(zip(unstable.get_xdata(), unstable.get_ydata())) == [(43, 25), (35, 20)]
    seen = {}

    def fake_calibrate(model, n, m, observations, **kwargs):  # optimise.calibrate is tested in test_optimise
        seen.update(model=model, observations=observations, **kwargs)
        return optimise.CalibrationResult(0.62, 1e-9, np.array([0.62]), 1, [], [])

    monkeypatch.setattr(optimise, "calibrate", fake_calibrate)
    key(explorer, "a")
    # Two stable points at 43 deg give the interval [12, 16] deg, in radians for calibrate.
    assert seen["observations"] == [pytest.approx((43 * DEG, 12 * DEG, 16 * DEG))]
    assert explorer.view.e == pytest.approx(0.62) and explorer.atlas.view.e == pytest.approx(0.62)
    assert "calibrated e = 0.6200" in explorer.status.get_text()
    explorer.slider.set_val(0.5)


def test_basin_of_a_stable_orbit_holds_its_own_state(explorer):
    from wedgejax.basins import Label

    click(explorer, explorer.ax_atlas, 43.0, 15.0)
    key(explorer, "b")
    b = explorer.basin
    assert b.label.shape == ex.BASIN_SHAPE
    centre = b.label[np.argmin(np.abs(b.vn)), np.argmin(np.abs(b.phase))]
    assert centre == Label.TARGET  # the orbit's own state (offset 0) converges to it
    assert explorer.ax_basin.images


def test_worker_thread_gives_the_same_atlas(explorer):
    view = explorer.atlas.view
    threaded = ex.Explorer("rotational", 1, 1, view.e, theta=view.theta, amplitude=view.amplitude, resolution=RES,
                           point=(43.0, 15.0), threaded=True)
    try:
        # The window opens at once, saying what it computes; results arrive when the GUI polls.
        assert threaded.atlas is None and threaded.busy.get_visible()
        threaded.wait()
        assert threaded.jobs.pool is not None
        assert np.array_equal(threaded.atlas.stability, explorer.atlas.stability)
        assert threaded.orbit.stability == "stable"
        # The toolbar's zoom sets the limits; the window says it is computing; the timer's poll recomputes.
        threaded.ax_atlas.set_xlim(40.0, 46.0)
        threaded.ax_atlas.set_ylim(10.0, 16.0)
        assert threaded.busy.get_visible()
        threaded.poll()
        threaded.wait()
        assert threaded.atlas.view.theta == (40.0, 46.0) and not threaded.busy.get_visible()
        # A slider dragged on while the atlas computes: only the last value's atlas is drawn.
        for e in (0.6, 0.65, 0.7):
            threaded.slider.set_val(e)
        threaded.wait()
        assert threaded.atlas.view.e == pytest.approx(0.7)
        threaded.slider.set_val(0.6)
        threaded.slider.set_val(0.7)  # and back before it finished: the stale atlas is not drawn
        threaded.wait()
        assert threaded.atlas.view.e == pytest.approx(0.7) and not threaded.busy.get_visible()
    finally:
        threaded.close()


def test_the_orbit_selector_switches_the_family(explorer):
    from wedgejax.orbits import rotational_minimum_amplitude

    labels = [t.get_text() for t in explorer.orbit_radio.labels]
    explorer.orbit_radio.set_active(labels.index("(3, 2)"))  # what a click on the label does
    a = explorer.atlas
    assert (a.view.n, a.view.m) == (3, 2) and explorer.orbit.point["n"] == 3
    # The (3, 2) period-one orbit exists above its own minimum amplitude (58), with m = 2.
    a_min = np.rad2deg(np.asarray(rotational_minimum_amplitude(2, a.theta[:, None] * DEG, a.view.e)))
    clear = np.abs(a.amplitude[None, :] - a_min) > 1e-9 * a_min
    assert np.array_equal(a.exists[clear], (a.amplitude[None, :] >= a_min)[clear])
    before = compilations()
    explorer.orbit_radio.set_active(labels.index("(1, 1)"))  # back to the first family: compiled already
    assert (explorer.atlas.view.n, explorer.atlas.view.m) == (1, 1) and compilations() == before


def test_snapshot_verb_writes_the_opening_view(tmp_path, capsys):
    from wedgejax import cli_explore
    from wedgejax.cli import UserError

    parser = argparse.ArgumentParser()
    cli_explore.register(parser.add_subparsers())
    out = tmp_path / "view.png"
    args = parser.parse_args(["explore", "--theta", "20:60", "--amplitude", "1:30", "--resolution", str(RES),
                              "--snapshot", str(out), "--no-basin", "--point", "43:15"])
    assert args.func(args) == 0
    assert "wrote" in capsys.readouterr().out
    assert matplotlib.image.imread(out).shape[1] > 600
    for bad in (["--theta", "0:60"], ["--e", "2"], ["--resolution", "1"], ["--n", "1", "--m", "2"],
                ["--model", "ball"], ["--observations", "30:8:7"]):
        args = parser.parse_args(["explore", *bad, "--snapshot", str(out)])
        with pytest.raises(UserError):
            args.func(args)
