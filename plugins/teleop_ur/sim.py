"""A local UR e-Series controller simulator speaking UR's protocols (``teleop ur-sim``).

The unmodified ``ur_rtde`` library connects to it as to a robot:
- dashboard server (29999): the text commands ``ur_rtde`` and an operator use
  (``PolyscopeVersion``, ``is in remote control``, ``running``, ``stop``, ``robotmode``,
  ``safetystatus``, ``unlock protective stop``, ``power on``, ``brake release``, ...) and,
  as the pendant's buttons, ``sim estop``, ``sim release``, ``sim protective_stop``,
  ``sim drop_link``, ``sim stall <s>``, and ``sim raised <kind>`` (when that fault was last
  raised, ``time.monotonic_ns``), ``sim last <kind>`` (its newest log line) (simulator
  only);
- RTDE (30004), protocol v2: version negotiation, controller version, output and input
  recipes by variable name with UR's types (NOT_FOUND, IN_USE), start/pause, data packages
  at the requested frequency (≤ 500 Hz);
- script interfaces (30001-30003): an uploaded ``rtde_control`` program "runs": its
  command-register protocol is executed (input_int_register 0 = command, input double
  registers = arguments, output_int_register 0 = 1 ready / 2 done) for speedl, servol,
  speedj, speed_stop, servo_stop, zero_ftsensor, set_watchdog / watchdog, stop script.

The arm is the ``mujoco`` backend's UR5e-class scene, loaded through the console's plugin
registry: joints, TCP pose and the contact wrench come from its physics (2 ms steps).
The simulator's base frame is the scene's ``B``. Faults: a protective stop when the TCP
force exceeds ``protective_stop_n``, an e-stop, a dropped RTDE link, a stalled data stream,
and the RTDE watchdog expiring (the program stops, the arm halts). ``raised_ns`` records
when each fault was raised (``time.monotonic_ns``).
"""

from __future__ import annotations

import math
import re
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from console import Command, DeviceError, TaskSetup, registry
from teleop_ur import rtde_wire as w
from teleop_ur.frames import pose_from_ur, pose_to_ur, twist_from_ur, twist_to_ur

PORTS = {"dashboard": 29999, "primary": 30001, "secondary": 30002, "realtime": 30003,
         "rtde": 30004}
PERIOD_S = 0.002
READY, DONE = 1, 2
"""``output_int_register 0`` of the control script: ready for a command / done with it."""
CONTINUOUS = frozenset({6, 9, 10, 11, 24, 58, 66, 67, 68, 69})
"""Commands the script keeps executing without a done signal (the client does not wait)."""
SPEEDJ, SPEEDL, SERVOJ, ZERO_FT, SPEED_STOP, SERVO_STOP, SET_WATCHDOG, STOP_SCRIPT = \
    9, 10, 11, 8, 15, 16, 35, 255
SERVOL = 24
GRIPPER_REGISTER = "input_double_register_20"
"""The simulated gripper's closure (0 open .. 1 closed): a register a client sets with
``rtde_io``'s ``setInputDoubleRegister(20, x)`` (a simulator convention, not UR's)."""
STOP_DECEL = 10.0
"""Deceleration of speed_stop / servo_stop / a halted program (m/s², rad/s²)."""


@dataclass
class _Client:
    """One RTDE connection."""

    sock: socket.socket
    lock: threading.Lock = field(default_factory=threading.Lock)
    outputs: list[tuple[int, list[str], struct.Struct, int]] = field(default_factory=list)
    inputs: dict[int, tuple[list[str], struct.Struct]] = field(default_factory=dict)
    started: bool = False
    alive: bool = True


class UrSim:
    """The simulated controller. ``start()`` binds and runs it in threads of its own;
    ``stop()`` (or the ``with`` block's end) ends every thread and closes every socket.

    Args:
        host: the address to bind (a loopback address: 127.0.0.1, 127.0.0.2, ...).
        ports: port overrides by name (``dashboard``, ``primary``, ``secondary``,
            ``realtime``, ``rtde``).
        version: the controller (PolyScope) version ``(major, minor, bugfix, build)``.
        remote_control: what ``is in remote control`` answers.
        protective_stop_n: TCP force magnitude that protective-stops the arm (N).
        backend_options: options of the ``mujoco`` backend that simulates the arm.
    """

    def __init__(self, host: str = "127.0.0.1", ports: dict[str, int] | None = None, *,
                 version: tuple[int, int, int, int] = (5, 11, 1, 108318),
                 remote_control: bool = True, protective_stop_n: float = 150.0,
                 backend_options: dict[str, Any] | None = None) -> None:
        self.host = host
        self.ports = {**PORTS, **(ports or {})}
        self.version = version
        self.remote_control = remote_control
        self.protective_stop_n = protective_stop_n
        self._backend_options = backend_options or {}
        self.lock = threading.RLock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._listeners: list[socket.socket] = []
        self._clients: list[_Client] = []
        self._others: list[socket.socket] = []
        self.raised_ns: dict[str, int] = {}
        self.log: list[str] = []
        self.commands: list[int] = []
        """Every command the control script executed (its number), in order."""
        self._reset_controller()

    # ------------------------------------------------------------------ state
    def _reset_controller(self) -> None:
        self.t = 0.0
        self.robot_mode = w.RUNNING
        self.safety_bits = 1 << w.NORMAL
        self.safety_mode = 1
        self.program = ""  # the running program's name ("" = none)
        self.runtime_state = 1
        self.registers: dict[str, Any] = {}
        self.input_seen_t: dict[str, float] = {}
        """When each input was last written, in controller time (s): the watchdog counts
        the controller's cycles, so a simulator the machine descheduled does not fire it."""
        self.reg_offset = 0
        self._executing = False
        self.speed_target = np.zeros(6)  # [ω, v] in B
        self.speed_accel = STOP_DECEL
        self.servo_target: np.ndarray | None = None  # 4×4 pose in B
        self.servo_lookahead = 0.1
        self.twist = np.zeros(6)
        self.watchdog: tuple[str, float] | None = None  # (variable, min frequency Hz)
        self.ft_offset = np.zeros(6)
        self.stall_until = 0.0
        self.gripper = 0.0

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> UrSim:
        """Load the arm, bind every port and start the controller.

        Raises:
            DeviceError: a port cannot be bound (named), or the scene does not load.
        """
        cls = registry().get("backend", "mujoco")
        self.arm = cls(self._backend_options)
        self.arm.open()
        self.arm.send(Command(np.array([0.0, 0.0, 0.0, 1e-3, 0.0, 0.0])))
        self.arm.step(PERIOD_S)  # the first moving step initialises the IK (≈ 0.5 s)
        self.state = self.arm.home(TaskSetup())
        servers: list[tuple[str, Callable[[socket.socket], None]]] = [
            ("dashboard", self._dashboard), ("rtde", self._rtde), ("primary", self._script),
            ("secondary", self._script), ("realtime", self._script)]
        try:
            for name, serve in servers:
                lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                try:
                    lst.bind((self.host, self.ports[name]))
                except OSError as exc:
                    lst.close()
                    raise DeviceError(f"ur-sim: cannot bind {name} port {self.host}:"
                                      f"{self.ports[name]}: {exc.strerror}") from None
                lst.listen(8)
                lst.settimeout(0.1)
                self._listeners.append(lst)
                self._spawn(self._accept, lst, serve)
        except DeviceError:
            self.stop()
            raise
        self._spawn(self._control_loop)
        return self

    def stop(self) -> None:
        """End every thread and close every socket (idempotent)."""
        self._stop.set()
        for s in [*self._listeners, *(c.sock for c in self._clients), *self._others]:
            _close(s)
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=2.0)
        self._threads.clear()
        self.arm_close()

    def arm_close(self) -> None:
        arm = getattr(self, "arm", None)
        if arm is not None:
            arm.close()

    def __enter__(self) -> UrSim:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _spawn(self, fn: Callable[..., None], *args: Any) -> None:
        t = threading.Thread(target=fn, args=args, daemon=True, name=f"ur-sim {fn.__name__}")
        self._threads.append(t)
        t.start()

    def _accept(self, lst: socket.socket, serve: Callable[[socket.socket], None]) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = lst.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._spawn(serve, conn)

    # ------------------------------------------------------------------ faults
    def _raise(self, kind: str, words: str) -> None:
        self.raised_ns[kind] = time.monotonic_ns()
        self.log.append(f"{self.t:.3f} {kind}: {words}")

    def protective_stop(self, words: str = "protective stop (C153)") -> None:
        """Protective-stop the arm: it halts, the program stops; an operator unlocks it
        (``unlock protective stop``)."""
        with self.lock:
            self.safety_bits = 1 << w.PROTECTIVE | 1 << w.SAFETY_STOPPED
            self.safety_mode = 3
            self._halt_program()
            self._raise("protective_stop", words)

    def estop(self) -> None:
        """Press the emergency stop: the arm halts and powers off, the program stops."""
        with self.lock:
            self.safety_bits = 1 << w.ESTOPPED | 1 << w.ROBOT_ESTOP | 1 << w.SAFETY_STOPPED
            self.safety_mode = 7
            self.robot_mode = 3
            self._halt_program()
            self._raise("estop", "emergency stop")

    def release(self) -> None:
        """Release the emergency stop button (the robot stays powered off)."""
        with self.lock:
            if self.safety_bits >> w.ESTOPPED & 1:
                self.safety_bits, self.safety_mode = 1 << w.NORMAL, 1

    def drop_link(self) -> None:
        """Drop every RTDE connection (the listener stays)."""
        with self.lock:
            self._raise("drop_link", "RTDE link dropped")
            for c in self._clients:
                c.alive = False
                _close(c.sock)

    def stall(self, seconds: float) -> None:
        """Send no data packages for ``seconds`` (connections stay open)."""
        with self.lock:
            self.stall_until = time.monotonic() + seconds
            self._raise("stall", f"data stream stalled for {seconds} s")

    def _halt_program(self) -> None:
        self.program = ""
        self.runtime_state = 1
        self.speed_target = np.zeros(6)
        self.speed_accel = STOP_DECEL
        self.servo_target = None
        self.watchdog = None
        self.arm.hold()
        self.twist = np.zeros(6)

    def tcp_pose(self) -> np.ndarray:
        """The simulated TCP pose in ``B`` (4×4)."""
        with self.lock:
            return self.state.eef.copy()

    # ------------------------------------------------------------------ controller
    def _control_loop(self) -> None:
        next_t = time.monotonic()
        n = 0
        while not self._stop.is_set():
            with self.lock:
                self._cycle()
                outputs = self._outputs()
                stalled = time.monotonic() < self.stall_until
            if not stalled:
                self._publish(outputs, n)
            n += 1
            next_t += PERIOD_S
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.05:  # far behind (a loaded machine): do not race to catch up
                next_t = time.monotonic()

    def _reg(self, kind: str, index: int, default: Any = 0) -> Any:
        return self.registers.get(f"input_{kind}_register_{index + self.reg_offset}", default)

    def _doubles(self, first: int, count: int) -> np.ndarray:
        return np.array([float(self._reg("double", first + i, 0.0)) for i in range(count)])

    def _cycle(self) -> None:
        """One 2 ms controller cycle: the script, the watchdog, the arm, the safety."""
        if self.program:
            self._script_step()
        if self.program and self.watchdog is not None:
            var, hz = self.watchdog
            seen = self.input_seen_t.get(var, self.t)
            if self.t - seen > 1.0 / hz + 1e-9:
                self._raise("watchdog", f"RTDE watchdog: {var} not updated within "
                            f"{1e3 / hz:.0f} ms (last written at {seen:.3f} s): program "
                            "stopped")
                self._halt_program()
        target = np.zeros(6)
        accel = STOP_DECEL
        moving = bool(self.program) and self.robot_mode == w.RUNNING and \
            self.safety_bits == 1 << w.NORMAL
        if moving and self.servo_target is not None:
            err = _pose_error(self.servo_target, self.state.eef)
            target = err / max(self.servo_lookahead, PERIOD_S)
            accel = math.inf
        elif moving:
            target, accel = self.speed_target, self.speed_accel
        step = accel * PERIOD_S
        delta = target - self.twist
        for i in (0, 3):
            n = float(np.linalg.norm(delta[i:i + 3]))
            if n > step:
                delta[i:i + 3] *= step / n
        self.twist = self.twist + delta
        if not moving:
            self.twist = np.zeros(6) if not np.any(self.twist) else self.twist
        grip = self.registers.get(GRIPPER_REGISTER, 0.0)
        self.gripper = min(max(float(grip), 0.0), 1.0) if math.isfinite(grip) else 0.0
        self.arm.send(Command(self.twist.copy(), self.gripper))
        self.arm.step(PERIOD_S)
        self.state = self.arm.state()
        self.t += PERIOD_S
        force = float(np.linalg.norm(self.state.force))
        if force > self.protective_stop_n and not self.safety_bits >> w.PROTECTIVE & 1:
            self.protective_stop(f"protective stop (C153): TCP force {force:.0f} N over the "
                                 f"{self.protective_stop_n:.0f} N limit")

    def _script_step(self) -> None:
        """The control script's loop: one command register read."""
        cmd = int(self._reg("int", 0))
        out = f"output_int_register_{self.reg_offset}"
        if cmd == 0:
            self._executing = False
            self.registers[out] = READY
            return
        if cmd in CONTINUOUS:
            self._execute(cmd)
            self.registers[out] = READY
            return
        if self._executing:
            return
        self._executing = True
        self._execute(cmd)
        if self.program:
            self.registers[out] = DONE

    def _execute(self, cmd: int) -> None:
        if cmd not in self.commands:
            self.log.append(f"{self.t:.3f} command {cmd} first executed")
        if not self.commands or self.commands[-1] != cmd or cmd not in CONTINUOUS:
            self.commands.append(cmd)
        if cmd == SPEEDL:
            xd = self._doubles(0, 8)
            self.servo_target = None
            self.speed_target = twist_from_ur(xd[:6])
            self.speed_accel = max(float(xd[6]), 1e-3)
        elif cmd == SPEEDJ:
            self.servo_target = None
            self.speed_target = np.zeros(6)
        elif cmd == SERVOL:
            args = self._doubles(0, 11)
            self.servo_target = pose_from_ur(args[:6])
            self.servo_lookahead = float(args[9]) if args[9] > 0 else 0.1
        elif cmd in (SPEED_STOP, SERVO_STOP):
            a = float(self._reg("double", 0, 0.0))
            self.speed_accel = a if a > 0 else STOP_DECEL
            self.speed_target = np.zeros(6)
            self.servo_target = None
        elif cmd == ZERO_FT:
            self.ft_offset = np.concatenate([self.state.force, self.state.torque])
        elif cmd == SET_WATCHDOG:
            hz = float(self._reg("double", 0, 0.0))
            var = f"input_int_register_{self.reg_offset}"
            self.watchdog = (var, hz) if hz > 0 else None
            self.input_seen_t[var] = self.t
        elif cmd == STOP_SCRIPT:
            self._halt_program()

    # ------------------------------------------------------------------ outputs
    def _outputs(self) -> dict[str, Any]:
        s = self.state
        wrench = np.concatenate([s.force, s.torque]) - self.ft_offset
        status = (1 << w.POWER_ON if self.robot_mode >= 4 else 0) | (
            1 << w.PROGRAM_RUNNING if self.program else 0)
        pose = pose_to_ur(s.eef)
        speed = twist_to_ur(s.eef_twist)
        q, qd = s.q.tolist(), s.qd.tolist()
        return {
            "timestamp": self.t, "actual_q": q, "target_q": q, "actual_qd": qd, "target_qd": qd,
            "actual_TCP_pose": pose.tolist(), "target_TCP_pose": pose.tolist(),
            "actual_TCP_speed": speed.tolist(), "target_TCP_speed": speed.tolist(),
            "actual_TCP_force": wrench.tolist(), "ft_raw_wrench": wrench.tolist(),
            "robot_mode": self.robot_mode, "safety_mode": self.safety_mode,
            "safety_status": self.safety_mode, "robot_status_bits": status,
            "safety_status_bits": self.safety_bits, "runtime_state": self.runtime_state,
            "speed_scaling": 1.0, "target_speed_fraction": 1.0,
            "tcp_force_scalar": float(np.linalg.norm(s.force)),
            "joint_mode": [253] * 6, "actual_main_voltage": 48.0,
            "actual_robot_voltage": 48.0, "actual_execution_time": 0.1,
            **{k: v for k, v in self.registers.items()},
        }

    def _publish(self, values: dict[str, Any], n: int) -> None:
        for c in list(self._clients):
            if not (c.alive and c.started):
                continue
            for rid, names, st, every in c.outputs:
                if n % every:
                    continue
                flat: list[Any] = []
                for name, kind in zip(names, _types(names), strict=True):
                    fmt = w.FORMATS[kind]
                    count = int(fmt[:-1]) if len(fmt) > 1 else 1
                    v: Any = values.get(name)
                    if v is None:
                        v = [0] * count if count > 1 else (0.0 if kind == "DOUBLE" else 0)
                    if count > 1:
                        flat.extend(v)
                    else:
                        flat.append(bool(v) if kind == "BOOL" else v)
                self._send(c, w.pack(w.DATA_PACKAGE, bytes([rid]) + st.pack(*flat)))

    def _send(self, c: _Client, data: bytes) -> None:
        try:
            with c.lock:
                c.sock.sendall(data)
        except OSError:
            c.alive = False
            _close(c.sock)

    # ------------------------------------------------------------------ RTDE server
    def _rtde(self, sock: socket.socket) -> None:
        c = _Client(sock)
        sock.settimeout(0.5)
        with self.lock:
            self._clients.append(c)
        try:
            while c.alive and not self._stop.is_set():
                head = _recv(sock, w.HEADER.size, self._stop)
                if head is None:
                    break
                size, kind = w.HEADER.unpack(head)
                body = _recv(sock, size - w.HEADER.size, self._stop) if size > 3 else b""
                if body is None:
                    break
                reply = self._rtde_message(c, kind, body)
                if reply is not None:
                    self._send(c, w.pack(kind, reply))
        finally:
            c.alive = False
            _close(sock)
            with self.lock:
                if c in self._clients:
                    self._clients.remove(c)
                self._release_inputs(c)

    def _rtde_message(self, c: _Client, kind: int, body: bytes) -> bytes | None:
        if kind == w.REQUEST_PROTOCOL_VERSION:
            version = struct.unpack(">H", body[:2])[0] if len(body) >= 2 else 0
            return bytes([1 if version in (1, 2) else 0])
        if kind == w.GET_URCONTROL_VERSION:
            return struct.pack(">IIII", *self.version)
        if kind == w.SETUP_OUTPUTS:
            hz = struct.unpack(">d", body[:8])[0]
            names = w.names(body[8:])
            types = [w.output_type(n) or "NOT_FOUND" for n in names]
            if "NOT_FOUND" in types or not names:
                self.log.append(f"{self.t:.3f} output recipe refused: " + ", ".join(
                    n for n, t in zip(names, types, strict=True) if t == "NOT_FOUND"))
                return bytes([0]) + ",".join(types).encode()
            rid = len(c.outputs) + 1
            every = max(1, int(round(1.0 / (PERIOD_S * min(max(hz, 1.0), 500.0)))))
            with self.lock:
                c.outputs.append((rid, names, w.recipe_struct(types), every))
            return bytes([rid]) + ",".join(types).encode()
        if kind == w.SETUP_INPUTS:
            names = w.names(body)
            types = [w.input_type(n) or "NOT_FOUND" for n in names]
            with self.lock:
                owned = {n for o in self._clients if o is not c for rec in o.inputs.values()
                         for n in rec[0]}
                types = ["IN_USE" if n in owned and t != "NOT_FOUND" else t
                         for n, t in zip(names, types, strict=True)]
                if any(t in ("NOT_FOUND", "IN_USE") for t in types) or not names:
                    self.log.append(f"{self.t:.3f} input recipe refused: " + ", ".join(
                        f"{n} {t}" for n, t in zip(names, types, strict=True)
                        if t in ("NOT_FOUND", "IN_USE")))
                    return bytes([0]) + ",".join(types).encode()
                rid = len(c.inputs) + 1
                c.inputs[rid] = (names, w.recipe_struct(types))
            return bytes([rid]) + ",".join(types).encode()
        if kind == w.START:
            c.started = True
            return bytes([1])
        if kind == w.PAUSE:
            c.started = False
            return bytes([1])
        if kind == w.DATA_PACKAGE and body:
            rec = c.inputs.get(body[0])
            if rec is None:
                return None
            names, st = rec
            try:
                values = st.unpack(body[1:1 + st.size])
            except struct.error:
                return None
            with self.lock:
                for name, v in zip(names, values, strict=True):
                    self.registers[name] = v
                    self.input_seen_t[name] = self.t
            return None
        return None

    def _release_inputs(self, c: _Client) -> None:
        c.inputs.clear()

    # ------------------------------------------------------------------ script server
    def _script(self, sock: socket.socket) -> None:
        sock.settimeout(0.2)
        with self.lock:
            self._others.append(sock)
        buf = b""
        try:
            while not self._stop.is_set():
                try:
                    chunk = sock.recv(65536)
                except TimeoutError:
                    chunk = None
                except OSError:
                    return
                if chunk == b"":
                    self._run_script(buf)
                    return
                if chunk:
                    buf += chunk
                if buf and _complete(buf):
                    self._run_script(buf)
                    buf = b""
        finally:
            _close(sock)

    def _run_script(self, text: bytes) -> None:
        src = text.decode("utf-8", "replace")
        m = re.search(r"^def\s+(\w+)\s*\(\s*\)\s*:", src, re.M)
        if m is None:
            return
        with self.lock:
            if self.robot_mode != w.RUNNING or self.safety_bits != 1 << w.NORMAL:
                self.log.append(f"{self.t:.3f} program {m.group(1)} not started: robot not "
                                "ready")
                return
            off = re.search(r"reg_offset_int\s*=\s*(\d+)", src)
            self.reg_offset = int(off.group(1)) if off else 0
            self.program = m.group(1)
            self.runtime_state = 2
            self._executing = False
            self.speed_target = np.zeros(6)
            self.servo_target = None
            self.watchdog = None
            self.registers[f"output_int_register_{self.reg_offset}"] = READY
            self.log.append(f"{self.t:.3f} program {self.program} running")

    # ------------------------------------------------------------------ dashboard
    def _dashboard(self, sock: socket.socket) -> None:
        sock.settimeout(0.2)
        with self.lock:
            self._others.append(sock)
        buf = b""
        try:
            sock.sendall(b"Connected: Universal Robots Dashboard Server\n")
            while not self._stop.is_set():
                try:
                    chunk = sock.recv(4096)
                except TimeoutError:
                    continue
                if not chunk:
                    return
                buf += chunk
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    answer = self.dashboard(line.decode("utf-8", "replace").strip())
                    sock.sendall(answer.encode() + b"\n")
                    if answer == "Disconnected":
                        return
        except OSError:
            return
        finally:
            _close(sock)

    def dashboard(self, command: str) -> str:
        """The dashboard server's answer to one command line."""
        c = command.strip()
        low = c.lower()
        with self.lock:
            if low == "polyscopeversion":
                major, minor, bugfix, build = self.version
                return f"URSoftware {major}.{minor}.{bugfix}.{build} (Mar 22 2022)"
            if low == "is in remote control":
                return "true" if self.remote_control else "false"
            if low == "running":
                return f"Program running: {'true' if self.program else 'false'}"
            if low == "programstate":
                return f"{'PLAYING' if self.program else 'STOPPED'} {self.program or '<unnamed>'}"
            if low == "stop":
                if self.program:
                    self._halt_program()
                return "Stopped"
            if low == "robotmode":
                return f"Robotmode: {w.ROBOT_MODES[self.robot_mode]}"
            if low in ("safetystatus", "safetymode"):
                return f"{c[:1].upper()}{low[1:]}: {w.SAFETY_MODES[self.safety_mode]}"
            if low == "unlock protective stop":
                if not self.safety_bits >> w.PROTECTIVE & 1:
                    return "Cannot unlock protective stop until 5s after occurrence. " \
                           "Always inspect cause of protective stop before unlocking"
                self.safety_bits, self.safety_mode = 1 << w.NORMAL, 1
                return "Protective stop releasing"
            if low == "get serial number":
                return "20235500001"
            if low == "get robot model":
                return "UR5"
            if low == "get loaded program":
                return "No program loaded"
            if low == "close safety popup":
                return "closing safety popup"
            if low == "power on":
                if self.safety_bits != 1 << w.NORMAL:
                    return "Failed to execute: power on"
                self.robot_mode = max(self.robot_mode, 5)
                return "Powering on"
            if low == "power off":
                self._halt_program()
                self.robot_mode = 3
                return "Powering off"
            if low == "brake release":
                if self.robot_mode < 5:
                    return "Failed to execute: brake release"
                self.robot_mode = w.RUNNING
                return "Brake releasing"
            if low == "quit":
                return "Disconnected"
            if low == "sim estop":
                self.estop()
                return "sim: emergency stop pressed"
            if low == "sim release":
                self.release()
                return "sim: emergency stop released"
            if low == "sim protective_stop":
                self.protective_stop()
                return "sim: protective stop"
            if low == "sim drop_link":
                self.drop_link()
                return "sim: RTDE link dropped"
            if low.startswith("sim last "):
                kind = low.split()[2]
                return next((ln for ln in reversed(self.log)
                             if ln.split()[1:2] == [f"{kind}:"]), "none")
            if low.startswith("sim raised "):
                return str(self.raised_ns.get(low.split()[2], 0))
            if low.startswith("sim stall"):
                try:
                    seconds = float(low.split()[2])
                except (IndexError, ValueError):
                    return "sim: usage: sim stall SECONDS"
                self.stall(seconds)
                return f"sim: data stream stalled for {seconds:g} s"
        return f"could not understand: '{c}'"


def _types(names: list[str]) -> list[str]:
    return [w.output_type(n) or "DOUBLE" for n in names]


def _pose_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """``[ω, v]`` that carries ``current`` to ``target`` in one second (B, about the TCP)."""
    from console import log_so3

    rot = log_so3(target[:3, :3] @ current[:3, :3].T)
    return np.concatenate([rot, target[:3, 3] - current[:3, 3]])


def _complete(buf: bytes) -> bool:
    """A whole program arrived: it ends with a top-level ``end`` line."""
    lines = [ln for ln in buf.decode("utf-8", "replace").splitlines() if ln.strip()]
    return bool(lines) and lines[-1] == "end"


def _recv(sock: socket.socket, n: int, stop: threading.Event) -> bytes | None:
    """Exactly ``n`` bytes, or None when the peer closed or the simulator stops."""
    data = b""
    while len(data) < n:
        if stop.is_set():
            return None
        try:
            chunk = sock.recv(n - len(data))
        except TimeoutError:
            continue
        except OSError:
            return None
        if not chunk:
            return None
        data += chunk
    return data


def _close(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    sock.close()
