"""The ``ur-rtde`` backend: a UR e-Series arm through SDU Robotics' ``ur_rtde``.

Each tick ``step`` waits (at most one period) for the controller's next state and reads
``actual_q``, ``actual_qd``, ``actual_TCP_pose``, ``actual_TCP_speed``, ``actual_TCP_force``
and the robot and safety status through ``rtde_receive``; ``send`` gives the governed twist
to ``rtde_control`` as ``speedL`` (or as a ``servoL`` target integrated from the measured
pose); that write of the command register is also the kick of the RTDE watchdog, which
``home`` arms at ``watchdog_hz``: when the console dies, hangs or loses the link, the
controller stops the program and the arm.
``hold()`` is ``speedStop`` (``servoStop`` in servol control) when the data stream is
fresh, a zero ``speedL`` otherwise (never a call that waits on a dead link).

Frames: the UR base frame is ``base_pose`` in ``B`` (identity by default); poses, twists and
wrenches are converted in ``teleop_ur.frames``. Forces are UR's ``actual_TCP_force``, zeroed
with ``zeroFtSensor`` at every ``home`` (trial start).

The controller's safety is reported, never hidden: a protective stop, an emergency stop,
reduced mode, a violation or fault, a lost RTDE link, a stalled data stream, a robot not
running and a stopped program each set ``RobotState.robot_fault`` with the controller's
words, which latches ROBOT_FAULT. The backend never unlocks a protective stop, powers the
arm or releases brakes: once the operator has cleared the stop on the pendant and the
robot runs again, it restarts its control program (zero motion) so that the operator's
recover can succeed.

Connecting checks the dashboard server first (29999): no controller, a wrong host, a
controller older than PolyScope 5.4 or one not in remote control is a ``DeviceError`` of
one line, before anything moves.
"""

from __future__ import annotations

import math
import re
import socket
import threading
import time
from typing import Any

import numpy as np

from console import (
    Command,
    DeviceError,
    Limits,
    Option,
    RobotBackend,
    RobotState,
    TaskSetup,
    require,
)
from teleop_ur import rtde_wire as w
from teleop_ur.frames import pose_from_ur, pose_to_ur, twist_from_ur, twist_to_ur, wrench_from_ur

MIN_VERSION = (5, 4)
"""The oldest PolyScope the backend drives (e-Series, 500 Hz RTDE, the RTDE watchdog)."""
DASHBOARD_PORT = 29999
UR5E_Q_LIMIT = (2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)
"""Joint position limits of a UR5e (rad, ±)."""
UR5E_QD_MAX = math.pi
"""Joint speed limit of a UR5e (rad/s)."""
RESTART_EVERY_S = 0.5
LINK_SETTLE_S = 1.0
"""After the link was last seen lost, the control interface is left alone this long (its
receive thread reconnects it, replacing its state: a call meanwhile can crash ur_rtde), and
the loss is reported (s)."""
RECEIVED = ("timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "actual_TCP_speed",
            "actual_TCP_force", "robot_mode", "safety_mode", "robot_status_bits",
            "safety_status_bits", "runtime_state")
"""The controller outputs the backend reads (RTDE output recipe)."""
"""The control program is restarted at most this often (s)."""


class UrRtdeBackend(RobotBackend):
    """UR e-Series arm over RTDE (``ur_rtde``)."""

    name = "ur-rtde"
    description = "UR e-Series arm over RTDE (ur_rtde): speedL / servoL, controller safety"
    requires_device = True
    options = (
        Option("host", "str", "", "the controller's address (a profile names it; no default)"),
        Option("frequency_hz", "float", 500.0, "RTDE frequency (Hz)", min=1.0, max=500.0),
        Option("control", "str", "speedl", "how the twist is sent",
               choices=("speedl", "servol")),
        Option("acceleration", "float", 4.0, "speedL acceleration toward each new twist "
               "(m/s²); the governor's limits act first", min=0.01, max=20.0),
        Option("stop_deceleration", "float", 10.0, "speedStop / servoStop deceleration "
               "(m/s²)", min=0.1, max=40.0),
        Option("servo_lookahead_s", "float", 0.1, "servoL lookahead time (s)", min=0.03,
               max=0.2),
        Option("servo_gain", "float", 300.0, "servoL gain", min=100.0, max=2000.0),
        Option("tcp_offset", "floats", [], "TCP offset from the flange [x, y, z, rx, ry, rz] "
               "(m, rad); empty = the robot's installation"),
        Option("payload_kg", "float", 0.0, "payload mass (kg); 0 = the robot's installation",
               min=0.0, max=5.0),
        Option("payload_cog", "floats", [0.0, 0.0, 0.0], "payload centre of gravity from "
               "the flange (m)", length=3),
        Option("base_pose", "floats", [0.0] * 6, "the robot's base frame in B [x, y, z, rx, "
               "ry, rz] (m, rad)", length=6),
        Option("watchdog_hz", "float", 20.0, "RTDE watchdog: the controller stops the program "
               "when no command arrives within 1 / this (Hz)", min=1.0, max=500.0),
        Option("connect_timeout_s", "float", 2.0, "give up connecting after this (s)",
               min=0.1, max=30.0),
        Option("stale_s", "float", 0.01, "no new controller state for this long is a stalled "
               "data stream (s)", min=0.004, max=1.0),
        Option("workspace_min", "floats", [0.15, -0.55, 0.01], "TCP workspace box, low corner "
               "in B (m)", length=3),
        Option("workspace_max", "floats", [0.85, 0.55, 0.70], "TCP workspace box, high corner "
               "in B (m)", length=3),
    )

    @classmethod
    def validate(cls, options: Any) -> list[str]:
        """A TCP offset has 6 numbers; the workspace box is not empty."""
        problems = []
        if len(options["tcp_offset"]) not in (0, 6):
            problems.append("tcp_offset: expected 6 numbers [x, y, z, rx, ry, rz] or none")
        if not all(a < b for a, b in zip(options["workspace_min"], options["workspace_max"],
                                         strict=True)):
            problems.append("workspace_min: must be below workspace_max on every axis (m)")
        return problems

    def __init__(self, options: dict[str, Any] | None = None, context: Any = None) -> None:
        super().__init__(options, context)
        self.host = str(self.opts["host"])
        self._base = pose_from_ur(np.asarray(self.opts["base_pose"], float))
        self._rc: Any = None
        self._rr: Any = None
        self._io = threading.Lock()
        self._hold = False
        self._twist = np.zeros(6)
        self._servo_target: np.ndarray | None = None
        self._fault = ""
        self._last_ts = -1.0
        self._fresh_at = 0.0
        self._restart_at = 0.0
        self._watchdog_armed = False
        self._link: tuple[float, str] | None = None  # when the link was lost, the words
        self._state: RobotState | None = None
        self.polyscope = ""

    # ---------------------------------------------------------------- connection
    def open(self) -> None:
        """Check the controller on its dashboard, then connect RTDE (idempotent).

        Raises:
            DeviceError: no controller at ``host``, a controller too old, one not in remote
                control, or RTDE failing to connect: one line naming the host.
        """
        if self._rc is not None:
            return
        if not self.host:
            raise DeviceError("ur-rtde: no host: set [backend] host = \"<the robot's "
                              "address>\" in the profile")
        self.polyscope = self._preflight()
        require("rtde_control", "teleop-console[ur]")
        import rtde_control
        import rtde_receive

        hz = float(self.opts["frequency_hz"])
        try:
            self._rr = rtde_receive.RTDEReceiveInterface(self.host, hz, list(RECEIVED))
            self._rc = rtde_control.RTDEControlInterface(self.host, hz)
        except RuntimeError as exc:
            self.close()
            raise DeviceError(f"ur-rtde: {self.host}: RTDE connection failed: "
                              f"{str(exc).strip().splitlines()[0]}") from None
        with self._io:
            if self.opts["tcp_offset"]:
                self._rc.setTcp([float(v) for v in self.opts["tcp_offset"]])
            if self.opts["payload_kg"] > 0:
                self._rc.setPayload(float(self.opts["payload_kg"]),
                                    [float(v) for v in self.opts["payload_cog"]])
        self._fresh_at = time.monotonic()

    def _preflight(self) -> str:
        """The dashboard's PolyScope version after checking it and remote control."""
        timeout = float(self.opts["connect_timeout_s"])
        where = f"{self.host}:{DASHBOARD_PORT}"
        try:
            with socket.create_connection((self.host, DASHBOARD_PORT), timeout=timeout) as s:
                f = s.makefile("rwb")
                f.readline()  # "Connected: Universal Robots Dashboard Server"

                def ask(cmd: str) -> str:
                    f.write(cmd.encode() + b"\n")
                    f.flush()
                    return f.readline().decode("utf-8", "replace").strip()

                version = ask("PolyscopeVersion")
                m = re.search(r"(\d+)\.(\d+)\.(\d+)", version)
                if m is None:
                    raise DeviceError(f"ur-rtde: {where} is not a UR dashboard server "
                                      f"(PolyscopeVersion answered {version!r})")
                if (int(m.group(1)), int(m.group(2))) < MIN_VERSION:
                    raise DeviceError(
                        f"ur-rtde: controller {self.host} runs PolyScope {m.group(0)}: too old; "
                        f"the backend needs an e-Series controller with PolyScope ≥ "
                        f"{MIN_VERSION[0]}.{MIN_VERSION[1]}")
                if ask("is in remote control").lower() != "true":
                    raise DeviceError(f"ur-rtde: robot {self.host} is not in remote control: "
                                      "switch the pendant to Remote Control (top right)")
                ask("quit")
                return m.group(0)
        except TimeoutError:
            raise DeviceError(f"ur-rtde: no answer from {where} within {timeout:g} s "
                              "(wrong host, or the robot is off?)") from None
        except ConnectionRefusedError:
            raise DeviceError(f"ur-rtde: no UR controller at {where}: connection refused "
                              "(wrong host, or the controller is not running?)") from None
        except socket.gaierror:
            raise DeviceError(f"ur-rtde: host {self.host!r} does not resolve") from None
        except OSError as exc:
            raise DeviceError(f"ur-rtde: cannot reach {where}: {exc.strerror or exc}") from None

    def _arm_watchdog(self) -> None:
        with self._io:
            self._watchdog_armed = bool(self._rc.setWatchdog(float(self.opts["watchdog_hz"])))

    def close(self) -> None:
        """Stop the arm and the control script, then disconnect (idempotent)."""
        rc, rr = self._rc, self._rr
        self._rc = self._rr = None
        if rc is not None:
            try:
                if self._link is None and rc.isConnected() and rc.isProgramRunning():
                    rc.speedStop(float(self.opts["stop_deceleration"]))
                    rc.stopScript()
            finally:
                rc.disconnect()
        if rr is not None:
            rr.disconnect()

    # ---------------------------------------------------------------- motion
    def home(self, setup: TaskSetup) -> RobotState:
        """Stop where the arm is (a real arm is never moved home unasked) and zero the F/T
        sensor; task objects are not placed (none are reported).

        Raises:
            DeviceError: the RTDE link is down (or was, within ``LINK_SETTLE_S``).
        """
        self._need()
        if not self._link_ok():
            raise DeviceError(f"ur-rtde: {self.host}: RTDE link lost; start the trial again "
                              "once the robot answers")
        self.hold()
        with self._io:
            self._rc.zeroFtSensor()
        self._arm_watchdog()
        with self._io:
            self._rc.kickWatchdog()
        self._twist = np.zeros(6)
        self._hold = False
        self._servo_target = None
        self.step(0.0)
        return self.state()

    def send(self, command: Command) -> None:
        """The governed twist to the controller; a non-finite one is a fault and the arm
        holds. Every call writes the command register the RTDE watchdog watches, once: the
        speedL / servoL itself, or (held) a kick; a kick right after a speedL would
        overwrite it before the controller's cycle read it."""
        self._need()
        twist = np.asarray(command.twist, dtype=float)
        values = twist.tolist() if twist.shape == (6,) else [math.nan]
        if not math.isfinite(sum(values)):
            self._fault = "non-finite or malformed command twist"
            self.hold()
            return
        moving = any(values)
        if self._hold and not moving:
            self._hold = False
        rc = self._rc
        if not self._link_ok():
            return  # a dead link: ur_rtde would block reconnecting; the watchdog stops the arm
        with self._io:
            if self._hold:  # held (also: the watchdog's hold came while this send ran)
                rc.kickWatchdog()
                return
            self._twist = twist
            if self.opts["control"] == "servol":
                self._servo(twist)
            else:
                rc.speedL(twist_to_ur(twist, self._base).tolist(),
                          float(self.opts["acceleration"]), 0.0)

    def _servo(self, twist: np.ndarray) -> None:
        """Advance the servoL target by the twist over one period, from the measured pose."""
        from console import exp_so3

        dt = self.context.period_s
        if self._servo_target is None or not any(twist.tolist()):
            self._servo_target = self.state().eef.copy()
        T = self._servo_target
        T[:3, :3] = exp_so3(twist[:3] * dt) @ T[:3, :3]
        T[:3, 3] += twist[3:] * dt
        self._rc.servoL(pose_to_ur(T, self._base).tolist(), 0.0, 0.0, dt,
                        float(self.opts["servo_lookahead_s"]), float(self.opts["servo_gain"]))

    def hold(self) -> None:
        """Zero motion now (any thread): speedStop (servoStop) while the data stream is
        fresh, a zero speedL otherwise; non-zero twists are ignored until a zero one."""
        self._hold = True
        self._twist = np.zeros(6)
        self._servo_target = None
        rc = self._rc
        if rc is None or not self._link_ok() or not self._io.acquire(timeout=0.05):
            return  # the RTDE watchdog stops the arm if the loop never sends again
        try:
            a = float(self.opts["stop_deceleration"])
            if self._fresh() and rc.isProgramRunning():
                if self.opts["control"] == "servol":
                    rc.servoStop(a)
                rc.speedStop(a)
            else:
                rc.speedL([0.0] * 6, a, 0.0)
        finally:
            self._io.release()

    def _fresh(self) -> bool:
        return time.monotonic() - self._fresh_at <= float(self.opts["stale_s"])

    def step(self, dt: float) -> None:
        """Wait for the controller's next state (until one newer than the last step's
        arrives, at most ``dt`` and one engine period) and restart the control program
        when the robot runs again after a stop the operator cleared."""
        self._need()
        rr = self._rr
        # at most one engine period: a real-time engine passes a late tick's whole length
        deadline = time.monotonic() + min(max(dt, 0.0), self.context.period_s)
        while True:
            ts = rr.getTimestamp()
            if ts != self._last_ts:
                self._last_ts = ts
                self._fresh_at = time.monotonic()
                break
            if time.monotonic() >= deadline:
                break
            time.sleep(0.0002)
        self._state = None
        self._maybe_restart()

    def _maybe_restart(self) -> None:
        """Reconnect a dropped receive link; restart the control program once the robot
        runs."""
        rr, rc = self._rr, self._rc
        now = time.monotonic()
        if not self._link_ok():
            # the control interface reconnects by itself (its receive thread); the receive
            # interface does not
            if not rr.isConnected() and now >= self._restart_at:
                self._restart_at = now + RESTART_EVERY_S
                with self._io:
                    rr.reconnect()
            return
        if rc.isProgramRunning():
            if not self._watchdog_armed:  # the program restarted: one blocking round trip
                self._arm_watchdog()
            return
        self._watchdog_armed = False
        if (now < self._restart_at or not self._fresh() or rr.getRobotMode() != w.RUNNING
                or rr.getSafetyStatusBits() != 1 << w.NORMAL):
            return
        self._restart_at = now + RESTART_EVERY_S
        with self._io:
            rc.reuploadScript()

    def state(self) -> RobotState:
        """The controller's state in ``B`` (see the module docstring)."""
        if self._state is not None:
            return self._state
        self._need()
        rr = self._rr
        q = np.asarray(rr.getActualQ(), float)
        qd = np.asarray(rr.getActualQd(), float)
        eef = pose_from_ur(np.asarray(rr.getActualTCPPose(), float), self._base)
        speed = np.asarray(rr.getActualTCPSpeed(), float)
        force, torque = wrench_from_ur(np.asarray(rr.getActualTCPForce(), float), self._base)
        self._state = RobotState(
            int(round(rr.getTimestamp() * 1e9)), q, qd, eef, twist_from_ur(speed, self._base),
            None, force, torque, 0.0, {}, frozenset(), self._fault, self._robot_fault())
        self._fault = ""
        return self._state

    def _robot_fault(self) -> str:
        """The controller's words for what stops the arm ("" when it runs)."""
        rr, rc = self._rr, self._rc
        words = []
        if not self._link_ok():
            assert self._link is not None
            words.append(self._link[1])
        elif not self._fresh():
            words.append(f"RTDE data stream stalled: no state for "
                         f"{(time.monotonic() - self._fresh_at) * 1e3:.0f} ms")
        safety = w.safety_words(rr.getSafetyStatusBits())
        if safety:
            words.append(safety)
        mode = rr.getRobotMode()
        if mode != w.RUNNING:
            words.append(f"robot mode {w.ROBOT_MODES.get(mode, mode)}")
        if self._link is None and not rc.isProgramRunning():
            words.append("control program stopped")
        if not words:
            return ""
        return f"UR {self.host}: {', '.join(words)} (clear it on the pendant, then recover)"

    def _link_ok(self) -> bool:
        """Both interfaces connected, and ``LINK_SETTLE_S`` since the link was last seen
        lost (a reconnection restarts the control program without the watchdog armed)."""
        if not (self._rr.isConnected() and self._rc.isConnected()):
            self._link = (time.monotonic(), "RTDE link lost")
            self._watchdog_armed = False
            return False
        if self._link is not None:
            if time.monotonic() - self._link[0] < LINK_SETTLE_S:
                return False
            self._link = None
        return True

    def _need(self) -> None:
        if self._rc is None:
            self.open()

    def limits(self) -> Limits:
        """A UR5e's joint limits, π rad/s, and the TCP workspace box."""
        q = np.asarray(UR5E_Q_LIMIT)
        return Limits(-q, q, np.full(6, UR5E_QD_MAX),
                      np.asarray(self.opts["workspace_min"], float),
                      np.asarray(self.opts["workspace_max"], float))

    def capabilities(self) -> frozenset[str]:
        """Arm and force sensing (UR's TCP force)."""
        return frozenset({"arm", "force"})
