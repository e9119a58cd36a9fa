"""The path tasks (DESIGN.md §12): ``circle`` and ``heading``, scored from the TCP path.

No objects; the figure is shown in a plane of ``B`` (``center``, ``plane``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from console import (
    ModeEvent,
    Option,
    RobotState,
    SafetyStatus,
    TaskSetup,
    TaskStatus,
    TaskView,
    TrialResult,
)
from teleop_mujoco.tasks.scoring import Scored

PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


def planar_extents(points: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Principal extents of a (roughly planar) 3-D path.

    The path is centred and its two largest principal axes ``e1, e2`` (SVD) span the
    plane; the extents are ``max − min`` of the projections on them.

    Args:
        points: (N, 3) positions (m), N ≥ 3.

    Returns:
        (major, minor) extents (m) and the (2, 3) principal axes.
    """
    pts = np.asarray(points, float)
    c = pts - pts.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    proj = c @ vt[:2].T
    ext = proj.max(axis=0) - proj.min(axis=0)
    major, minor = float(max(ext)), float(min(ext))
    return major, minor, vt[:2]


def size_shape(points: np.ndarray) -> tuple[float, float]:
    """Size (geometric mean of the two principal extents, m) and shape (major/minor)."""
    major, minor, _ = planar_extents(points)
    return math.sqrt(major * minor), (major / minor if minor > 0 else math.inf)


class PathTask(Scored):
    """Records the TCP path from first motion; planar geometry in a chosen plane."""

    def _reset_path(self) -> None:
        self._reset_common()
        c = np.asarray(self.opts["center"], float)
        self.center = c
        i, j = PLANES[self.opts["plane"]]
        self.u = np.eye(3)[i]
        self.v = np.eye(3)[j]
        self.path: list[np.ndarray] = []
        self._every = max(1, int(round(0.01 / max(self.context.period_s, 1e-4))))
        self._n = 0
        self._recording = True

    def _record(self, state: RobotState) -> None:
        if self.t_first_motion is None or self.done or not self._recording:
            return
        self._n += 1
        if self._n % self._every == 0:
            self.path.append(state.position.copy())


PATH_OPTIONS = (
    Option("center", "floats", [0.45, 0.0, 0.25], "figure centre in B (m)", length=3,
           min=-1.5, max=1.5),
    Option("plane", "str", "xy", "the plane of the figure (axes of B)",
           choices=tuple(PLANES)),
)


class CircleTask(PathTask):
    """Draw a circle; score the EEF path's size and shape (CWR paper Tables 4–5).

    Size = geometric mean of the path's two principal extents, shape = major / minor
    (DESIGN.md §12). ``size_ratio`` compares the size with the displayed circle's
    diameter; the EEF-vs-hand ratios come from dividing by the same figures of the
    operator's hand path (``planar_extents`` on the recorded truth).
    The path counts from when the TCP first comes within ``start_tolerance`` of the
    shown start point; the trial ends once it has swept ``turns`` turns around the centre,
    and succeeds only when the drawn path matches the shown circle: its size within
    ``size_tolerance`` of the diameter and its shape at most ``max_shape``.
    """

    name = "circle"
    description = "draw a circle; EEF path size and shape ratios (principal extents)"
    result_fields = (("size_ratio", "size ratio"), ("shape", "shape"), ("size_m", "size (m)"),
                     ("turns", "turns"))
    options = (*PATH_OPTIONS,
               Option("radius", "float", 0.06, "displayed circle radius (m)", min=0.005,
                      max=0.5),
               Option("turns", "float", 1.0, "turns to draw before the trial ends", min=0.25,
                      max=10.0),
               Option("start_tolerance", "float", 0.01, "drawing starts within this of the "
                      "start point (m)", min=0.001, max=0.2),
               Option("size_tolerance", "float", 0.2, "a success's size may differ from the "
                      "shown diameter by this share (1)", min=0.01, max=1.0),
               Option("max_shape", "float", 1.3, "a success's shape (major / minor) is at most "
                      "this (1; the paper's Table 5 worst is 1.30)", min=1.0, max=10.0))

    def reset(self, rng: np.random.Generator) -> TaskSetup:
        """No objects; the circle is shown, centred at ``center`` in ``plane``."""
        self._reset_path()
        self._angle = 0.0
        self._prev_angle: float | None = None
        self.t_end: int | None = None
        self.t_start: int | None = None
        self._recording = False
        self.phase = "to start"
        return TaskSetup()

    def update(self, state: RobotState, safety: SafetyStatus,
               events: Sequence[ModeEvent]) -> TaskStatus:
        """Track the swept angle around the centre; end after ``turns`` turns."""
        self._common(state, safety)
        if self.done:
            return TaskStatus(self.phase, True, self.success)
        d = state.position - self.center
        if self.t_start is None:
            start = self.opts["radius"] * self.u
            if float(np.linalg.norm(d - start)) > self.opts["start_tolerance"]:
                return TaskStatus(self.phase)
            self.t_start = state.t_ns
            self._recording = True
        self._record(state)
        a = math.atan2(float(d @ self.v), float(d @ self.u))
        r = math.hypot(float(d @ self.u), float(d @ self.v))
        if r > 0.3 * self.opts["radius"]:
            if self._prev_angle is not None:
                step = (a - self._prev_angle + math.pi) % (2 * math.pi) - math.pi
                self._angle += step
            self._prev_angle = a
            self.phase = "drawing"
        if abs(self._angle) >= 2 * math.pi * self.opts["turns"] and len(self.path) >= 10:
            self.done, self.phase = True, "done"
            self.success = self._matches()
            self.t_end = state.t_ns
        return TaskStatus(self.phase, self.done, self.success)

    def _matches(self) -> bool:
        """The drawn path's size within ``size_tolerance`` of the diameter, shape at most
        ``max_shape``."""
        size, shape = size_shape(np.array(self.path))
        ratio = size / (2 * self.opts["radius"])
        return abs(ratio - 1.0) <= self.opts["size_tolerance"] and shape <= self.opts["max_shape"]

    def result(self) -> TrialResult:
        """size_m, shape, size_ratio (vs the displayed diameter), turns drawn."""
        metrics = {"turns": abs(self._angle) / (2 * math.pi)}
        if len(self.path) >= 10:
            size, shape = size_shape(np.array(self.path))
            metrics.update(size_m=size, shape=shape,
                           size_ratio=size / (2 * self.opts["radius"]))
        elapsed = None
        if self.t_end is not None and self.t_start is not None:
            elapsed = (self.t_end - self.t_start) * 1e-9
        return TrialResult(self.name, self.success, total_time_s=elapsed,
                           max_force_n=self.forces.max_n, time_over_threshold_s=self.forces.over_s,
                           force_stops=self.forces.stops, metrics=metrics)

    def view(self, state: RobotState) -> TaskView:
        """The circle (goal ``circle`` = centre + radius), its start and quarter points."""
        r = self.opts["radius"]
        targets = {"center": self.center.copy(), "start": self.center + r * self.u,
                   "quarter": self.center + r * self.v}
        return TaskView(state.t_ns, state.position.copy(), state.gripper,
                        goals={"circle": np.array([*self.center, r])}, targets=targets,
                        phase=self.phase, force=np.asarray(state.force))


class HeadingTask(PathTask):
    """A cross-shaped motion: out and back along +u, −u, +v, −v of the chosen plane.

    Run it at several body headings (the IMU operator's option); the EEF stroke
    directions must not depend on the heading (CWR paper Fig. 9). Metrics: each axis's
    stroke direction in the plane (principal axis of its samples farther than twice the
    waypoint tolerance from the centre; degrees from ``u`` resp. ``v``), their
    orthogonality error and the strokes' extents.
    """

    name = "heading"
    description = "cross-shaped motion; EEF stroke directions (compare across body headings)"
    result_fields = (("orthogonality_deg", "orthogonality (deg)"),
                     ("direction_u_deg", "u direction (deg)"), ("length_u_m", "u length (m)"),
                     ("direction_v_deg", "v direction (deg)"), ("length_v_m", "v length (m)"),
                     ("waypoints", "waypoints"))
    options = (*PATH_OPTIONS,
               Option("arm", "float", 0.08, "cross arm length (m)", min=0.01, max=0.4),
               Option("tolerance", "float", 0.01, "a waypoint counts as reached within this (m)",
                      min=0.001, max=0.1))
    SEQUENCE = ("+u", "center", "-u", "center", "+v", "center", "-v", "center")

    def reset(self, rng: np.random.Generator) -> TaskSetup:
        """No objects; the cross is shown centred at ``center``."""
        self._reset_path()
        self.k = 0
        self._strokes: dict[str, list[np.ndarray]] = {"u": [], "v": []}
        self.t_end: int | None = None
        return TaskSetup()

    def _waypoints(self) -> dict[str, np.ndarray]:
        a = self.opts["arm"]
        c = self.center
        return {"center": c.copy(), "+u": c + a * self.u, "-u": c - a * self.u,
                "+v": c + a * self.v, "-v": c - a * self.v}

    def update(self, state: RobotState, safety: SafetyStatus,
               events: Sequence[ModeEvent]) -> TaskStatus:
        """Advance through the waypoint sequence; record each axis's stroke samples."""
        self._common(state, safety)
        if self.done:
            return TaskStatus(self.phase, True, self.success)
        n_before = len(self.path)
        self._record(state)
        if len(self.path) > n_before and float(np.linalg.norm(
                self.path[-1] - self.center)) > 2 * self.opts["tolerance"]:
            # the arms only: near the centre an operator turns toward the next waypoint
            self._strokes["u" if self.k < 4 else "v"].append(self.path[-1])
        target = self._waypoints()[self.SEQUENCE[self.k]]
        if float(np.linalg.norm(state.position - target)) <= self.opts["tolerance"]:
            self.k += 1
            if self.k == len(self.SEQUENCE):
                self.done, self.success, self.phase = True, True, "done"
                self.t_end = state.t_ns
                return TaskStatus(self.phase, True, True)
        self.phase = f"stroke {self.k + 1}/{len(self.SEQUENCE)}"
        return TaskStatus(self.phase, self.done, self.success)

    def _direction(self, pts: list[np.ndarray]) -> tuple[float, float] | None:
        if len(pts) < 10:
            return None
        p = np.array(pts) - np.array(pts).mean(axis=0)
        pu, pv = p @ self.u, p @ self.v
        _, _, vt = np.linalg.svd(np.stack([pu, pv], axis=1), full_matrices=False)
        ang = math.degrees(math.atan2(vt[0, 1], vt[0, 0]))
        ang = (ang + 90.0) % 180.0 - 90.0  # a line's direction, in (-90, 90]
        proj = np.stack([pu, pv], axis=1) @ vt[0]
        return ang, float(proj.max() - proj.min())

    def result(self) -> TrialResult:
        """direction_u_deg, direction_v_deg (from u), orthogonality_deg, lengths (m)."""
        metrics: dict[str, float] = {"waypoints": float(self.k)}
        du = self._direction(self._strokes["u"])
        dv = self._direction(self._strokes["v"])
        if du:
            metrics.update(direction_u_deg=du[0], length_u_m=du[1])
        if dv:
            ang_v = dv[0] - 90.0 if dv[0] > 0 else dv[0] + 90.0  # measured from v
            metrics.update(direction_v_deg=ang_v, length_v_m=dv[1])
        if du and dv:
            diff = abs(((du[0] - dv[0]) + 90.0) % 180.0 - 90.0)
            metrics["orthogonality_deg"] = abs(90.0 - diff)
        elapsed = None
        if self.t_end is not None and self.t_first_motion is not None:
            elapsed = (self.t_end - self.t_first_motion) * 1e-9
        return TrialResult(self.name, self.success, total_time_s=elapsed,
                           max_force_n=self.forces.max_n, time_over_threshold_s=self.forces.over_s,
                           force_stops=self.forces.stops, metrics=metrics)

    def view(self, state: RobotState) -> TaskView:
        """The cross's waypoints and the next one to reach (``next``)."""
        wp = self._waypoints()
        targets = dict(wp)
        targets["next"] = wp[self.SEQUENCE[min(self.k, len(self.SEQUENCE) - 1)]]
        return TaskView(state.t_ns, state.position.copy(), state.gripper, targets=targets,
                        phase=self.phase, force=np.asarray(state.force))
