"""Contact classification: which classes of geometry touch, from MuJoCo's contact list.

Geoms are classified once by name prefix (``robot_``, ``object_``, ``table``,
``fixture_``); a step's contacts become the set of sorted class pairs, e.g.
``("robot", "object")``. The same contacting-geom list gives the same pairs, so lists are
remembered (up to ``kept`` of them, then forgotten and relearnt).
"""

from __future__ import annotations

from typing import Any

import numpy as np

CLASSES = ("", "robot", "object", "table", "fixture")
"""Contact classes by code (0 = not classified), in pair order."""
PREFIXES = (("robot_", 1), ("object_", 2), ("table", 3), ("fixture_", 4))
"""Geom name prefix -> class code."""


def geom_classes(mujoco: Any, model: Any) -> list[int]:
    """Class code of every geom of ``model`` (0: none of the prefixes)."""
    codes = [0] * model.ngeom
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        for prefix, code in PREFIXES:
            if name.startswith(prefix):
                codes[g] = code
    return codes


class ContactClassifier:
    """Class pairs of contacting geoms, remembered by the geom ids' bytes."""

    def __init__(self, codes: list[int]) -> None:
        self._codes = codes
        self._pairs: dict[int, frozenset[tuple[str, str]]] = {}  # by pair bit set
        self._seen: dict[bytes, frozenset[tuple[str, str]]] = {}  # by geom ids

    def classify(self, geoms: np.ndarray, kept: int) -> frozenset[tuple[str, str]]:
        """The class pairs of the contacts' geom ids ``geoms`` (ncon, 2); ``kept``: how many
        geom lists to remember before forgetting them all."""
        raw = geoms.tobytes()
        out = self._seen.get(raw)
        if out is None:
            cls = self._codes
            key = 0
            for g1, g2 in geoms.tolist():
                c1, c2 = cls[g1], cls[g2]
                if c1 and c2:
                    key |= 1 << (c1 * 8 + c2 if c1 <= c2 else c2 * 8 + c1)
            out = self._pairs.get(key)
            if out is None:
                out = frozenset((CLASSES[c // 8], CLASSES[c % 8]) for c in range(64)
                                if key >> c & 1)
                self._pairs[key] = out
            if len(self._seen) >= kept:
                self._seen.clear()
            self._seen[raw] = out
        return out
