"""Animations: the frames follow the simulated motion, the shower's pucks are one drive period apart,
and the GIF written is a valid GIF with the frames asked for."""

import jax.numpy as jnp
import numpy as np
import pytest
from compiled_orbits import ROTATIONAL
from PIL import Image

import wedgejax as wj
from wedgejax.animate import juggling_frames, write_animation
from wedgejax.cli import main
from wedgejax.simulate import positions_at, prepend, simulate

DEG = np.pi / 180


@pytest.fixture(scope="module")
def shower():
    orbit = ROTATIONAL(2, 1, 43 * DEG, 0.5, 7.45 * DEG)
    return orbit, juggling_frames(orbit.state, orbit.params, duration=2.5, fps=8, pucks=2)


def test_frames_follow_the_simulated_parabolas_inside_the_wedge(shower):
    orbit, frames = shower
    assert frames.balls.shape == (2, 20, 2) and frames.edges.shape == (20, 2, 2, 2)
    assert np.all(np.isfinite(frames.balls))
    theta = float(orbit.params.theta)
    x, y = frames.balls[..., 0], frames.balls[..., 1]
    # Inside the wedge (up to the edges' small rotation, A = 7.45 deg) and never above the apex of
    # the higher toss: y <= E / g with the energy (4) of the flights.
    assert np.all(np.abs(x) <= y * np.tan(theta + 8 * DEG) + 1e-9)
    sim = simulate(orbit.state, orbit.params, 12)
    states, times, edges = prepend(orbit.state, sim)
    energy = np.max(np.asarray(wj.flight.energy(states.vr, states.vn, states.r, np.tan(theta), 9.81)))
    assert np.all(y <= energy / 9.81 + 1e-9) and y.max() > 0.9 * energy / 9.81 * 0.5
    # Puck 1 is the simulated orbit sampled at the frame times (an independent sampling).
    ref = np.asarray(positions_at(states, times, edges, orbit.params, jnp.asarray(frames.t)))
    np.testing.assert_allclose(frames.balls[0], ref, atol=1e-12)


def test_the_two_pucks_of_the_shower_are_one_drive_period_apart(shower):
    orbit, frames = shower
    period = 2 * np.pi / float(orbit.params.omega)
    sim = simulate(orbit.state, orbit.params, 12)
    states, times, edges = prepend(orbit.state, sim)
    later = np.asarray(positions_at(states, times, edges, orbit.params, jnp.asarray(frames.t + period)))
    np.testing.assert_allclose(frames.balls[1], later, atol=1e-12)
    # The orbit lasts two drive periods, so the pucks are never at the same place.
    gap = np.hypot(*(frames.balls[0] - frames.balls[1]).T)
    assert gap.min() > 0.05
    # The edges move with the drive: one drive period (8 frames) later they are where they were.
    assert period * 8 == pytest.approx(8.0)
    np.testing.assert_allclose(frames.edges[8:], frames.edges[:-8], atol=1e-9)
    assert np.ptp(frames.edges[:, 0, 1, 0]) > 0.01  # they do move


def test_write_animation_gives_a_valid_gif_with_the_frames(tmp_path, shower):
    _, frames = shower
    few = frames._replace(t=frames.t[:4], balls=frames.balls[:, :4], edges=frames.edges[:4])
    out = write_animation(few, tmp_path / "shower.gif", fps=8, dpi=30, title="test")
    data = out.read_bytes()
    assert data[:6] in (b"GIF87a", b"GIF89a")
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 4
    with pytest.raises(ValueError, match=".gif or .mp4"):
        write_animation(few, tmp_path / "shower.avi")


def test_cli_animate_writes_the_shower(tmp_path, capsys):
    out = tmp_path / "juggle.gif"
    argv = ["animate", "--model", "rotational", "--theta", "43", "--e", "0.5", "--amplitude", "7.45", "--n", "2",
            "--m", "1", "--pucks", "2", "--duration", "0.5", "--fps", "6", "--dpi", "30", "--out", str(out)]
    assert main(argv) == 0
    assert "3 frames" in capsys.readouterr().out
    with Image.open(out) as im:
        assert im.n_frames == 3
    assert main(argv[:-1] + [str(tmp_path / "juggle.avi")]) == 2
    assert "error: --out" in capsys.readouterr().err
