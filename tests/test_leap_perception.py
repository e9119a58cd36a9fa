"""The simulated Leap operator sees the scene as a person does (never the exact poses)
and searches for the hole as the paper's operators did."""

from __future__ import annotations

import numpy as np
from teleop_leap.operator import Perception
from teleop_leap.planner import SEARCH_MAX_M, SEARCH_SPEED_M_S, spiral


def test_things_are_misjudged_consistently_and_hidden_under_the_gripper():
    p = Perception(np.random.default_rng(3), depth_sd_m=0.0015, lateral_sd_m=0.0001)
    eef = np.array([0.4, 0.0, 0.3])
    peg = np.array([0.5, 0.2, 0.05, 1.0, 0.0, 0.0, 0.0])
    hole = np.array([0.3, -0.2, 0.04, 0.01])
    objs, goals, targets = p.scene(eef, False, {"peg": peg}, {"hole": hole},
                                   {"grasp": peg[:3] + [0, 0, 0.05], "place": hole[:3]})
    err = objs["peg"][:3] - peg[:3]
    assert np.linalg.norm(err) > 1e-5 and np.abs(err[0]) > np.abs(err[1:]).max()  # depth
    np.testing.assert_array_equal(objs["peg"][3:], peg[3:])        # the rest as it is
    np.testing.assert_allclose(targets["grasp"] - (peg[:3] + [0, 0, 0.05]), err)  # shared
    np.testing.assert_allclose(targets["place"] - hole[:3], goals["hole"][:3] - hole[:3])
    again = p.scene(eef, False, {"peg": peg}, {"hole": hole}, {})[0]["peg"]
    np.testing.assert_array_equal(again, objs["peg"])               # the same misjudgement
    # under the gripper the peg is hidden: moved there, it is still where it was judged
    above = np.array([0.5, 0.2, 0.2])
    moved = peg.copy()
    moved[:2] += 0.01
    hidden = p.scene(above, False, {"peg": moved}, {}, {})[0]["peg"]
    np.testing.assert_array_equal(hidden, objs["peg"])
    held = p.scene(above, True, {"peg": moved}, {}, {})[0]["peg"]   # held: in plain sight
    np.testing.assert_allclose(held[:3] - moved[:3], err)
    p.new_trial()
    fresh = p.scene(eef, False, {"peg": peg}, {}, {})[0]["peg"]
    assert not np.allclose(fresh, objs["peg"])


def test_the_search_spiral_passes_within_the_clearance_of_every_point():
    """Every point of a 3 mm disc is passed within the 0.08 mm clearance, at
    the stated speed."""
    t = np.arange(0.0, 200.0, 0.002)
    path = np.array([spiral(x) for x in t[:: 5]])
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert np.median(steps) / (5 * 0.002) < 1.5 * SEARCH_SPEED_M_S
    assert np.abs(path).max() <= SEARCH_MAX_M + 1e-9
    g = np.linspace(-0.003, 0.003, 25)
    pts = np.array([(x, y) for x in g for y in g if x * x + y * y <= 0.003 ** 2])
    near = [np.min(np.linalg.norm(path - q, axis=1)) for q in pts]
    assert max(near) < 0.00008, max(near)   # the clearance (half a pitch, 0.075, + sampling)
