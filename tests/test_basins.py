"""Basins of attraction: batched = one by one, escapes labelled as escapes, mirror orbits, time scaling."""

import json

import jax.numpy as jnp
import numpy as np
import pytest
from compiled_orbits import LINEAR

from wedgejax import basins as bs
from wedgejax.cli import main
from wedgejax.models import step_reason
from wedgejax.params import State
from wedgejax.reasons import Reason
from wedgejax.simulate import orbit_cycle, simulate

DEG = np.pi / 180
IMPACTS = 300


def _point(states, *index):
    return State(*(leaf[index] for leaf in states))


PHASES = np.array([-1.0, -0.5, -0.1, 0.0, 0.15, 0.5, 1.0])  # one grid shape for all tests: one compilation
VELOCITIES = np.array([-0.1, 0.0, 0.02])


def test_basins_batched_equal_one_by_one(rot11):
    starts = bs.slice_starts(rot11, "vn", VELOCITIES, "phase", PHASES)
    assert starts.vn.shape == (3, 7)
    batched = bs.classify(starts, rot11, impacts=IMPACTS)
    labels = np.asarray(batched.label)
    # The grid holds both outcomes, so the comparison can fail either way.
    assert (labels == bs.Label.TARGET).any() and (labels == bs.Label.ESCAPED).any()
    for i in range(3):
        for j in range(7):
            one = bs.classify(_point(starts, i, j), rot11, impacts=IMPACTS)
            assert int(one.label) == labels[i, j]
            assert int(one.reason) == int(batched.reason[i, j])
            assert int(one.period) == int(batched.period[i, j])
    # The orbit's own start (the centre) is the target, found as a cycle of its period.
    assert labels[1, 3] == bs.Label.TARGET and int(batched.period[1, 3]) == 1 and float(batched.distance[1, 3]) < 1e-10
    # Offsets are relative: vn by |V_n*|, the phase in radians; the rest stays on the orbit.
    np.testing.assert_allclose(np.asarray(starts.vn[:, 0]), float(rot11.state.vn) * (1 + VELOCITIES))
    np.testing.assert_allclose(np.asarray(starts.phase[0]), float(rot11.state.phase) + PHASES)
    assert np.all(np.asarray(starts.r) == float(rot11.state.r))


def test_a_start_that_never_impacts_again_is_labelled_escaped(rot11):
    # A slow launch steeply down the edge falls back on the edge it left: no impact on the other one.
    dead = State(jnp.asarray(-3.0), jnp.asarray(0.3), jnp.asarray(1.0), jnp.asarray(0.5))
    code = int(step_reason(dead, rot11.params, 0))
    assert code == Reason.SAME_EDGE_FIRST
    result = bs.classify(dead, rot11, impacts=IMPACTS)
    assert int(result.label) == bs.Label.ESCAPED and int(result.reason) == code and int(result.period) == 0
    # One that bounces a few times first: the code of its first inadmissible flight, from a plain simulation.
    later = rot11.state._replace(phase=rot11.state.phase + 1.0)
    sim = simulate(later, rot11.params, IMPACTS)
    assert int(sim.reason) != Reason.OK and int(sim.reasons[0]) == Reason.OK
    result = bs.classify(later, rot11, impacts=IMPACTS)
    assert int(result.label) == bs.Label.ESCAPED and int(result.reason) == int(sim.reason)


def test_mirror_orbit_of_the_linear_wedge_is_the_swapped_pattern():
    """Linear actuation: both edges obey one law, so the target's left-edge state is itself an orbit
    (the pattern turned the other way round), with the two flight times swapped."""
    orbit = LINEAR(2, 1, 44 * DEG, 0.7, 0.225)  # stable: spectral radius ~0.85
    assert bool(orbit.exists) and orbit.period == 2
    mirror = bs.mirror_orbit(orbit)
    assert bool(mirror.exists)
    left = _point(orbit_cycle(orbit), 1)
    np.testing.assert_allclose(np.asarray(mirror.state.vector()), np.asarray(left.vector()), atol=1e-9)
    np.testing.assert_allclose(np.asarray(mirror.flight_times), np.asarray(orbit.flight_times)[::-1], rtol=1e-9)
    starts = State(*(jnp.stack([a, b]) for a, b in zip(orbit.state, left)))
    result = bs.classify(starts, orbit, impacts=IMPACTS)
    assert list(np.asarray(result.label)) == [bs.Label.TARGET, bs.Label.MIRROR]


def test_basins_are_invariant_under_the_time_scaling_of_the_drive(rot21):
    """omega -> 2 omega with V -> V/2, R -> R/4 and the same phases is the same motion, twice as fast
    (Section V: omega is a temporal scaling factor); every label must be the same."""
    s = rot21.state
    fast = rot21._replace(state=State(s.vr / 2, s.vn / 2, s.r / 4, s.phase), flight_times=rot21.flight_times / 2,
                          params=rot21.params._replace(omega=2 * rot21.params.omega))
    # No mirror search (it finds none for this orbit: the drive offsets (64) are tied to the target).
    slow = bs.classify(bs.slice_starts(rot21, "vn", VELOCITIES, "phase", PHASES), rot21, impacts=IMPACTS, mirror=False)
    quick = bs.classify(bs.slice_starts(fast, "vn", VELOCITIES, "phase", PHASES), fast, impacts=IMPACTS, mirror=False)
    np.testing.assert_array_equal(np.asarray(slow.label), np.asarray(quick.label))
    assert len(set(np.asarray(slow.label).ravel().tolist())) > 1
    # The period-two orbit itself (the centre) is the target, as a cycle of two impacts.
    assert int(slow.label[1, 3]) == bs.Label.TARGET and int(slow.period[1, 3]) == 2


def test_period_two_basin_is_narrower_in_phase_than_period_one(rot11, rot21):
    """Section VI-B: period-two orbits are more sensitive to the initial phase (1-D scans through each orbit)."""
    phases = np.linspace(-0.6, 0.6, 21)

    def width(orbit):
        # The 21 starts laid out in the (3, 7) shape of the other tests (one compiled kernel).
        starts = orbit.state._replace(phase=orbit.state.phase + jnp.asarray(phases.reshape(3, 7)))
        starts = State(*jnp.broadcast_arrays(*starts))
        label = np.asarray(bs.classify(starts, orbit, impacts=IMPACTS, mirror=False).label).ravel()
        return bs.connected_width(label == bs.Label.TARGET, phases)

    one, two = width(rot11), width(rot21)
    assert 0 < two < one < 1.2  # the (1, 1) run must end inside the scanned range


def test_connected_width_counts_the_run_through_zero():
    offsets = np.linspace(-1, 1, 11)
    mask = np.array([1, 0, 0, 1, 1, 1, 1, 0, 1, 1, 1], bool)  # run through 0: indices 3..6
    assert bs.connected_width(mask, offsets) == pytest.approx(0.8)
    assert bs.connected_width(~mask, offsets) == 0.0


# ----------------------------------------------------------------------------------------
# wedgejax basins
# ----------------------------------------------------------------------------------------

ARGS = ["basins", "--model", "rotational", "--theta", "43", "--e", "0.5", "--amplitude", "15", "--n", "1", "--m", "1",
        "--x-range=-0.6:0.6:7", "--y-range=-0.1:0.1:3", "--impacts", str(IMPACTS)]


def test_cli_basins_writes_labels_and_an_image(tmp_path, capsys, rot11):
    npz, png = tmp_path / "b.npz", tmp_path / "b.png"
    assert main(ARGS + ["--out", str(npz), "--out", str(png)]) == 0
    out = capsys.readouterr().out
    assert "target" in out and str(png) in out
    data = np.load(npz, allow_pickle=False)
    meta = json.loads(str(data["metadata"]))
    ref = bs.classify(bs.slice_starts(rot11, "vn", np.linspace(-0.1, 0.1, 3), "phase", np.linspace(-0.6, 0.6, 7)),
                      rot11, impacts=IMPACTS)
    np.testing.assert_array_equal(data["label"], np.asarray(ref.label))
    assert meta["labels"][0] == "target" and meta["fractions"]["target"] == pytest.approx(
        float(np.mean(np.asarray(ref.label) == 0)))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("extra, needle", [
    (["--x", "speed"], "unknown coordinate"),
    (["--x", "vn"], "two different"),
    (["--out", "b.txt"], ".npz"),
    (["--x-range=1:2"], "START:STOP:COUNT"),
])
def test_cli_basins_bad_input_is_one_line(capsys, extra, needle):
    assert main(ARGS + extra) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("wedgejax basins: error:") and needle in err and "\n" not in err
