"""The ``point`` backend: a bare EEF rigid body, a workspace box and a virtual wall.

The TCP follows the governed twist exactly (first-order, no dynamics). Below the wall
plane ``z = wall_z`` the wall pushes back with ``F_z = k (wall_z − z) − c ż`` (N), the
force the environment exerts on the tool, in B; nothing else touches it.
"""

from __future__ import annotations

import numpy as np

from console import (
    Command,
    Limits,
    Option,
    RobotBackend,
    RobotState,
    Shape,
    TaskSetup,
    exp_so3,
)


class PointBackend(RobotBackend):
    """An EEF point robot in B; no joints, no singularities."""

    name = "point"
    description = "bare EEF rigid body with a workspace box and a virtual wall (test fixture)"
    options = (
        Option("home", "floats", [0.4, 0.0, 0.3], "home TCP position in B (m)", length=3,
               min=-2.0, max=2.0),
        Option("workspace_min", "floats", [0.1, -0.5, 0.0], "workspace box low corner (m)",
               length=3, min=-2.0, max=2.0),
        Option("workspace_max", "floats", [0.8, 0.5, 0.7], "workspace box high corner (m)",
               length=3, min=-2.0, max=2.0),
        Option("wall_z", "float", 0.05, "height of the virtual wall plane in B (m)",
               min=-2.0, max=2.0),
        Option("wall_stiffness", "float", 5000.0, "wall stiffness k (N/m)", min=0.0, max=1e6),
        Option("wall_damping", "float", 20.0, "wall damping c (N·s/m)", min=0.0, max=1e4),
        Option("gripper_speed", "float", 0.2, "gripper finger speed (m/s)", min=0.001, max=2.0),
        Option("gripper_stroke", "float", 0.085, "gripper full opening (m)", min=0.0, max=0.5),
    )

    @classmethod
    def validate(cls, options) -> list[str]:
        """The workspace box is not empty: ``workspace_min < workspace_max`` on every axis."""
        low, high = options["workspace_min"], options["workspace_max"]
        if all(a < b for a, b in zip(low, high, strict=True)):
            return []
        return [f"workspace_min: {list(low)} must be below workspace_max {list(high)} on "
                f"every axis (m)"]

    def open(self) -> None:
        self._home = np.array(self.opts["home"], dtype=float)
        self._T = np.eye(4)
        self._T[:3, 3] = self._home
        self._twist = np.zeros(6)
        self._cmd = Command.hold()
        self._held = False
        self._opening = self.opts["gripper_stroke"]
        self._t_ns = 0

    def home(self, setup: TaskSetup) -> RobotState:
        if not hasattr(self, "_T"):
            self.open()
        self._T = np.eye(4)
        self._T[:3, 3] = self._home
        self._twist = np.zeros(6)
        self._cmd = Command.hold()
        self._held = False
        self._opening = self.opts["gripper_stroke"]
        return self.state()

    def send(self, command: Command) -> None:
        tw = np.asarray(command.twist, dtype=float)
        ok = tw.shape == (6,) and bool(np.all(np.isfinite(tw)))
        if ok and self._held:  # held: until the governor's stop arrives
            self._held = bool(np.any(tw))
            ok = not self._held
        self._cmd = command if ok else Command.hold(command.gripper)

    def hold(self) -> None:
        """Zero twist now (any thread); non-zero twists are ignored until a zero one."""
        self._held = True
        self._cmd = Command.hold(getattr(self, "_cmd", Command.hold()).gripper)

    def step(self, dt: float) -> None:
        if not (np.isfinite(dt) and dt > 0):
            return
        # held: no motion whatever the command (a ``send`` under way in the loop's thread may
        # write its command after the watchdog's ``hold``)
        tw = np.zeros(6) if self._held else np.asarray(self._cmd.twist, dtype=float)
        self._T[:3, :3] = exp_so3(tw[:3] * dt) @ self._T[:3, :3]
        self._T[:3, 3] += tw[3:] * dt
        self._twist = tw.copy()
        g = self._cmd.gripper
        if g is not None and np.isfinite(g):
            want = (1.0 - float(np.clip(g, 0, 1))) * self.opts["gripper_stroke"]
            step = self.opts["gripper_speed"] * dt
            self._opening += float(np.clip(want - self._opening, -step, step))
        self._t_ns += int(round(dt * 1e9))

    def state(self) -> RobotState:
        z, zd = self._T[2, 3], self._twist[5]
        depth = self.opts["wall_z"] - z
        fz = 0.0
        if depth > 0:
            fz = max(0.0, self.opts["wall_stiffness"] * depth - self.opts["wall_damping"] * zd)
        contacts = frozenset({("robot", "table")}) if depth > 0 else frozenset()
        return RobotState(t_ns=self._t_ns, q=np.zeros(0), qd=np.zeros(0), eef=self._T.copy(),
                          eef_twist=self._twist.copy(), jacobian=None,
                          force=np.array([0.0, 0.0, fz]), torque=np.zeros(3),
                          gripper=self._opening, contacts=contacts)

    def limits(self) -> Limits:
        return Limits(np.zeros(0), np.zeros(0), np.zeros(0),
                      np.array(self.opts["workspace_min"], dtype=float),
                      np.array(self.opts["workspace_max"], dtype=float))

    def frames(self, state: RobotState) -> dict[str, tuple[str, np.ndarray]]:
        """No links: the tool is its own body, straight on ``base``."""
        return {"tool": ("base", np.asarray(state.eef, dtype=float))}

    def scene(self) -> tuple[Shape, ...]:
        """The tool (a 30 mm sphere), the workspace box (translucent) and the wall plane."""
        low = np.asarray(self.opts["workspace_min"], float)
        high = np.asarray(self.opts["workspace_max"], float)
        box, wall = np.eye(4), np.eye(4)
        box[:3, 3] = (low + high) / 2
        wall[:3, 3] = ((low[0] + high[0]) / 2, (low[1] + high[1]) / 2, self.opts["wall_z"])
        extent = tuple(float(x) for x in high - low)
        return (Shape("tool", "tool", "sphere", np.eye(4), (0.03, 0.03, 0.03),
                      (0.9, 0.6, 0.1, 1.0)),
                Shape("workspace", "base", "box", box, extent,
                      (0.3, 0.5, 0.9, 0.08)),
                Shape("wall", "base", "box", wall, (extent[0], extent[1], 0.002),
                      (0.5, 0.5, 0.5, 0.5)))

    def capabilities(self) -> frozenset[str]:
        return frozenset({"gripper", "force"})
