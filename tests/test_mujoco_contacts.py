"""Contact classification on hand-made geom lists: sorted class pairs, unclassified geoms
ignored, and the same answers after the remembered lists are forgotten."""

from __future__ import annotations

import numpy as np
from teleop_mujoco.contacts import ContactClassifier

# geoms 0..5: table, robot, robot, object, fixture, unclassified
CODES = [3, 1, 1, 2, 4, 0]


def _pairs(c: ContactClassifier, geoms: list[tuple[int, int]], kept: int = 100):
    return c.classify(np.array(geoms, dtype=np.int32).reshape(-1, 2), kept)


def test_pairs_are_sorted_in_class_order_and_unclassified_geoms_ignored():
    c = ContactClassifier(CODES)
    assert _pairs(c, [(3, 1)]) == {("robot", "object")}
    assert _pairs(c, [(0, 3), (4, 3)]) == {("object", "table"), ("object", "fixture")}
    assert _pairs(c, [(2, 1), (0, 5), (5, 5)]) == {("robot", "robot")}
    assert _pairs(c, [(5, 0)]) == frozenset()


def test_forgetting_the_remembered_lists_changes_no_answer():
    lists = [[(3, 1)], [(0, 3)], [(1, 0), (3, 4)], [(2, 3), (0, 3)]]
    full, forgetful = ContactClassifier(CODES), ContactClassifier(CODES)
    for _ in range(3):
        for g in lists:
            assert _pairs(forgetful, g, kept=1) == _pairs(full, g)
