"""The Feigenbaum cascade of Holmes' bouncing ball, followed by flip switching (wedgejax.branch)."""

import numpy as np
import pytest

from wedgejax import branch as B

E = 0.5
G, OMEGA = 9.81, 2 * np.pi


@pytest.fixture(scope="module")
def cascade():
    return B.follow_flips(B.ball_problem(E, 1.2), 6, B.ContinuationPar(ds=0.01, ds_max=0.05, max_steps=300))


def test_period_one_flip_at_holmes_closed_form(cascade):
    gamma = cascade.flips[0] * OMEGA**2 / G
    assert abs(gamma - np.sqrt((np.pi * (1 - E) / (1 + E)) ** 2 + 1)) < 1e-8
    sp = cascade.branches[0].specials("flip")[0]
    assert sp.criticality == "supercritical" and np.min(np.abs(sp.multipliers + 1)) < 1e-9


def test_flip_ratios_approach_feigenbaum_delta(cascade):
    # flips of periods 1, 2, 4, 8, 16, 32: four ratios; the last within 0.05 of delta = 4.6692...
    assert len(cascade.flips) == 6
    assert [b.problem.period for b in cascade.branches] == [1, 2, 4, 8, 16, 32]
    assert np.all(np.diff(cascade.flips) > 0)
    assert abs(cascade.ratios[-1] - B.FEIGENBAUM_DELTA) < 0.05
    assert abs(cascade.ratios[-2] - B.FEIGENBAUM_DELTA) < 0.05


def test_doubled_branches_are_stable_between_their_flips(cascade):
    # Each doubled branch is born stable at its flip (supercritical) and has no multiplier -1 before its own.
    for br in cascade.branches[1:]:
        flip = br.specials("flip")
        assert len(flip) == 1
        assert br.points.stable[1:flip[0].index].all() and not br.points.stable[-1]


def test_branch_verb_on_the_ball(capsys):
    import argparse
    import json

    from wedgejax import cli_branch

    parser = argparse.ArgumentParser()
    cli_branch.register(parser.add_subparsers())
    args = parser.parse_args(["branch", "--model", "ball", "--e", "0.5", "--amplitude", "0.3:0.38",
                              "--follow-flips", "1", "--json"])
    assert args.func(args) == 0
    report = json.loads(capsys.readouterr().out)
    flips = [s for s in report["special_points"] if s["type"] == "flip"]
    gamma = flips[0]["amplitude_m"] * OMEGA**2 / G
    assert abs(gamma - np.sqrt((np.pi * (1 - E) / (1 + E)) ** 2 + 1)) < 1e-8
    assert flips[0]["period"] == 1 and flips[0]["criticality"] == "supercritical"
    assert [b["period"] for b in report["branches"]] == [1, 2]
