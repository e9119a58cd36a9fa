"""The recording's ``/scene`` (``foxglove.SceneUpdate``, DESIGN.md §13): the backend's
``Shape`` list and the task's goal areas as Foxglove scene entities, one entity per frame,
each locked to its ``/tf`` frame, so any backend that lists its geometry shows up the same
way. Built in the console process when the scene changes (after a ``home``); the writer
adds the timestamps (``console.recording.writer``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from console.kinematics.se3 import quat_from_matrix
from console.types import SHAPE_KINDS, Shape

GOAL_RGBA = (0.2, 0.8, 0.3, 0.25)
"""A goal area's disc; its boundary ring is drawn opaque."""
GOAL_THICKNESS_M = 0.002


def _pose(t: np.ndarray) -> dict:
    t = np.asarray(t, dtype=float)
    w, x, y, z = quat_from_matrix(t[:3, :3]).tolist()
    px, py, pz = t[:3, 3].tolist()
    return {"position": {"x": px, "y": py, "z": pz},
            "orientation": {"x": x, "y": y, "z": z, "w": w}}


def _color(rgba: Iterable[float]) -> dict:
    r, g, b, a = (float(v) for v in rgba)
    return {"r": r, "g": g, "b": b, "a": a}


def _vec(v: Iterable[float]) -> dict:
    x, y, z = (float(c) for c in v)
    return {"x": x, "y": y, "z": z}


def _entity(frame: str) -> dict:
    return {"id": f"scene/{frame}", "frame_id": frame, "frame_locked": True,
            "lifetime": {"sec": 0, "nsec": 0}, "metadata": [], "arrows": [], "cubes": [],
            "spheres": [], "cylinders": [], "lines": [], "triangles": [], "texts": [],
            "models": []}


def shape_problem(shape: Any) -> str:
    """Why ``shape`` is not a valid ``Shape`` ("" when it is)."""
    if not isinstance(shape, Shape):
        return f"scene() must list console.Shape values, not {shape!r:.60}"
    name = f"scene shape {shape.name!r:.40}"
    if shape.kind not in SHAPE_KINDS:
        return f"{name}: kind {shape.kind!r} is not one of {', '.join(SHAPE_KINDS)}"
    pose = np.asarray(shape.pose, dtype=float)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        return f"{name}: pose must be a finite (4, 4) transform"
    if len(shape.size) != 3 or not all(np.isfinite(shape.size)) or min(shape.size) < 0:
        return f"{name}: size must be 3 finite extents >= 0 (m)"
    if len(shape.rgba) != 4 or not all(0.0 <= float(c) <= 1.0 for c in shape.rgba):
        return f"{name}: rgba must be 4 numbers in 0..1"
    if shape.kind == "mesh":
        v = np.asarray(shape.vertices if shape.vertices is not None else np.zeros((0, 3)))
        f = np.asarray(shape.triangles if shape.triangles is not None else np.zeros((0, 3)))
        if v.ndim != 2 or v.shape[1:] != (3,) or f.ndim != 2 or f.shape[1:] != (3,) or (
                f.size and (f.min() < 0 or f.max() >= len(v))):
            return f"{name}: a mesh needs (n, 3) vertices and (m, 3) triangles indexing them"
    return ""


def _add(entity: dict, s: Shape) -> None:
    pose, size, color = np.asarray(s.pose, dtype=float), s.size, _color(s.rgba)
    if s.kind == "box":
        entity["cubes"].append({"pose": _pose(pose), "size": _vec(size), "color": color})
    elif s.kind == "sphere":
        entity["spheres"].append({"pose": _pose(pose), "size": _vec(size), "color": color})
    elif s.kind == "cylinder":
        entity["cylinders"].append({"pose": _pose(pose), "size": _vec(size),
                                    "bottom_scale": 1.0, "top_scale": 1.0, "color": color})
    elif s.kind == "capsule":  # a cylinder and a sphere at each end
        d, _, length = size
        entity["cylinders"].append({"pose": _pose(pose), "size": _vec((d, d, length)),
                                    "bottom_scale": 1.0, "top_scale": 1.0, "color": color})
        for end in (-0.5, 0.5):
            cap = pose.copy()
            cap[:3, 3] = pose[:3, 3] + pose[:3, 2] * (end * length)
            entity["spheres"].append({"pose": _pose(cap), "size": _vec((d, d, d)),
                                      "color": color})
    else:  # mesh: one triangle list
        v = np.asarray(s.vertices, dtype=float)
        idx = np.asarray(s.triangles, dtype=np.int64).reshape(-1)
        entity["triangles"].append({"pose": _pose(pose), "points": [
            _vec(p) for p in v[idx].tolist()], "color": color, "colors": [], "indices": []})


def _goal(entity: dict, name: str, goal: np.ndarray) -> None:
    """A goal area ``[x, y, z, r]`` (or ``[x, y, r]`` on the table): a disc and its
    boundary ring, in ``B``."""
    g = np.asarray(goal, dtype=float).reshape(-1)
    if g.size not in (3, 4) or not np.all(np.isfinite(g)) or g[-1] <= 0:
        return
    x, y, z, r = (*g[:2], 0.0, g[2]) if g.size == 3 else g
    at = np.eye(4)
    at[:3, 3] = (x, y, z + GOAL_THICKNESS_M / 2)
    entity["cylinders"].append({"pose": _pose(at), "size": _vec((2 * r, 2 * r,
                                                                 GOAL_THICKNESS_M)),
                                "bottom_scale": 1.0, "top_scale": 1.0,
                                "color": _color(GOAL_RGBA)})
    ring = [_vec((x + r * np.cos(a), y + r * np.sin(a), z + GOAL_THICKNESS_M))
            for a in np.linspace(0.0, 2 * np.pi, 48, endpoint=False)]
    entity["lines"].append({"type": 1, "pose": _pose(np.eye(4)), "thickness": 2.0,
                            "scale_invariant": True, "points": ring,
                            "color": _color((*GOAL_RGBA[:3], 1.0)), "colors": [],
                            "indices": []})
    entity["texts"].append({"pose": _pose(at), "billboard": True, "font_size": 14.0,
                            "scale_invariant": True, "color": _color((1, 1, 1, 1)),
                            "text": name})


def scene_entities(shapes: Iterable[Shape], goals: Mapping[str, np.ndarray]) -> list[dict]:
    """``foxglove.SceneEntity`` dicts (no timestamps) of ``shapes`` (one entity per frame)
    and of the task's goal areas (entity ``scene/goals`` in ``base``).

    Raises:
        ValueError: a shape that is not valid (``shape_problem``), or a name used twice.
    """
    entities: dict[str, dict] = {}
    names: set[str] = set()
    for s in shapes:
        problem = shape_problem(s)
        if problem:
            raise ValueError(problem)
        if s.name in names:
            raise ValueError(f"scene shape {s.name!r} is listed twice")
        names.add(s.name)
        entity = entities.get(s.frame)
        if entity is None:
            entity = entities[s.frame] = _entity(s.frame)
        _add(entity, s)
    if goals:
        entity = _entity("base")
        entity["id"] = "scene/goals"
        for name, goal in goals.items():
            _goal(entity, str(name), goal)
        entities["#goals"] = entity
    return list(entities.values())
