"""UR's RTDE wire format (protocol v2, big-endian), the variable types of UR's RTDE guide,
and the controller's status bits and mode words. No I/O.

A package is ``uint16 size`` (header included), ``uint8 type``, then the payload.
"""

from __future__ import annotations

import re
import struct

HEADER = struct.Struct(">HB")
REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")

FORMATS = {"BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i",
           "DOUBLE": "d", "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i",
           "VECTOR6UINT32": "6I"}
"""UR's RTDE types and their struct codes."""

_V6 = "VECTOR6D"
OUTPUTS = {
    "timestamp": "DOUBLE", "target_q": _V6, "target_qd": _V6, "target_qdd": _V6,
    "target_current": _V6, "target_moment": _V6, "actual_q": _V6, "actual_qd": _V6,
    "actual_current": _V6, "actual_current_window": _V6, "joint_control_output": _V6,
    "actual_TCP_pose": _V6, "actual_TCP_speed": _V6, "actual_TCP_force": _V6,
    "target_TCP_pose": _V6, "target_TCP_speed": _V6, "actual_digital_input_bits": "UINT64",
    "joint_temperatures": _V6, "actual_execution_time": "DOUBLE", "robot_mode": "INT32",
    "joint_mode": "VECTOR6INT32", "safety_mode": "INT32", "safety_status": "INT32",
    "actual_tool_accelerometer": "VECTOR3D", "speed_scaling": "DOUBLE",
    "target_speed_fraction": "DOUBLE", "actual_momentum": "DOUBLE",
    "actual_main_voltage": "DOUBLE", "actual_robot_voltage": "DOUBLE",
    "actual_robot_current": "DOUBLE", "actual_joint_voltage": _V6,
    "actual_digital_output_bits": "UINT64", "runtime_state": "UINT32",
    "elbow_position": "VECTOR3D", "elbow_velocity": "VECTOR3D",
    "robot_status_bits": "UINT32", "safety_status_bits": "UINT32",
    "analog_io_types": "UINT32", "standard_analog_input0": "DOUBLE",
    "standard_analog_input1": "DOUBLE", "standard_analog_output0": "DOUBLE",
    "standard_analog_output1": "DOUBLE", "io_current": "DOUBLE",
    "tool_mode": "UINT32", "tool_analog_input_types": "UINT32",
    "tool_analog_input0": "DOUBLE", "tool_analog_input1": "DOUBLE",
    "tool_output_voltage": "INT32", "tool_output_current": "DOUBLE",
    "tool_temperature": "DOUBLE", "tcp_force_scalar": "DOUBLE",
    "output_bit_registers0_to_31": "UINT32", "output_bit_registers32_to_63": "UINT32",
    "input_bit_registers0_to_31": "UINT32", "input_bit_registers32_to_63": "UINT32",
    "tool_output_mode": "UINT8", "tool_digital_output0_mode": "UINT8",
    "tool_digital_output1_mode": "UINT8", "payload": "DOUBLE", "payload_cog": "VECTOR3D",
    "payload_inertia": _V6, "script_control_line": "UINT32", "ft_raw_wrench": _V6,
    "joint_position_deviation_ratio": _V6, "collision_detection_ratio": "DOUBLE",
    "time_scale_source": "INT32",
}
"""Controller outputs (RTDE guide), by name; registers are matched by ``register_type``."""

INPUTS = {
    "speed_slider_mask": "UINT32", "speed_slider_fraction": "DOUBLE",
    "standard_digital_output_mask": "UINT8", "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8", "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8", "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8", "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE", "standard_analog_output_1": "DOUBLE",
    "input_bit_registers0_to_31": "UINT32", "input_bit_registers32_to_63": "UINT32",
    "external_force_torque": _V6,
}
"""Controller inputs (RTDE guide), by name; registers are matched by ``register_type``."""

_REGISTER = re.compile(r"(input|output)_(bit|int|double)_register_(\d+)$")


def register_type(name: str) -> str | None:
    """The type of a general-purpose register variable (``input_int_register_3``: INT32);
    None if ``name`` is not one (bits 64–127, ints and doubles 0–47)."""
    m = _REGISTER.match(name)
    if m is None:
        return None
    kind, index = m.group(2), int(m.group(3))
    if kind == "bit":
        return "BOOL" if 64 <= index <= 127 else None
    return ("INT32" if kind == "int" else "DOUBLE") if index <= 47 else None


def output_type(name: str) -> str | None:
    """The RTDE type of a controller output, or None (NOT_FOUND)."""
    return OUTPUTS.get(name) or register_type(name)


def input_type(name: str) -> str | None:
    """The RTDE type of a controller input, or None (NOT_FOUND)."""
    if name.startswith("output_"):
        return None
    return INPUTS.get(name) or register_type(name)


def recipe_struct(types: list[str]) -> struct.Struct:
    """The struct of one data package's values (after the recipe id)."""
    return struct.Struct(">" + "".join(FORMATS[t] for t in types))


def pack(kind: int, payload: bytes = b"") -> bytes:
    """One package."""
    return HEADER.pack(HEADER.size + len(payload), kind) + payload


def names(payload: bytes) -> list[str]:
    """The comma-separated variable names of a setup request."""
    return [n.strip() for n in payload.decode("ascii", "replace").split(",") if n.strip()]


# --- controller status (RTDE guide: robot_status_bits, safety_status_bits, modes) ----------
POWER_ON, PROGRAM_RUNNING = 0, 1
"""``robot_status_bits``: bit numbers."""
SAFETY_BITS = ("normal mode", "reduced mode", "protective stopped", "recovery mode",
               "safeguard stopped", "system emergency stopped", "robot emergency stopped",
               "emergency stopped", "violation", "fault", "stopped due to safety")
"""``safety_status_bits``: what each bit (0..10) means, in UR's words."""
NORMAL, REDUCED, PROTECTIVE, RECOVERY, SAFEGUARD, SYSTEM_ESTOP, ROBOT_ESTOP, ESTOPPED, \
    VIOLATION, FAULT, SAFETY_STOPPED = range(11)
ROBOT_MODES = {-1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING",
               3: "POWER_OFF", 4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING",
               8: "UPDATING_FIRMWARE"}
RUNNING = 7
SAFETY_MODES = {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY",
                5: "SAFEGUARD_STOP", 6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP",
                8: "VIOLATION", 9: "FAULT", 10: "VALIDATE_JOINT_ID", 11: "UNDEFINED_SAFETY_MODE",
                12: "AUTOMATIC_MODE_SAFEGUARD_STOP", 13: "SYSTEM_THREE_POSITION_ENABLING_STOP"}
RUNTIME_STATES = {0: "STOPPING", 1: "STOPPED", 2: "PLAYING", 3: "PAUSING", 4: "PAUSED",
                  5: "RESUMING"}

_FAULT_BITS = (PROTECTIVE, SAFEGUARD, SYSTEM_ESTOP, ROBOT_ESTOP, ESTOPPED, VIOLATION, FAULT,
               SAFETY_STOPPED, REDUCED)


def safety_words(bits: int) -> str:
    """The controller's safety faults in its own words ("" when none): every set bit that
    stops or slows the arm (reduced mode included: the console does not run in it)."""
    return ", ".join(SAFETY_BITS[b] for b in _FAULT_BITS if bits >> b & 1)
