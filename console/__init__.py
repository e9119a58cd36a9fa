"""teleop-console: the core's public API. Plugins import only what is exported here.

Names are resolved on first use (PEP 562), so ``import console`` and ``teleop --help``
stay light; ``from console import Sample`` works as usual.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "console.errors": ("CalibrationError", "ConsoleError", "DeviceError", "EngineError",
                       "PluginError", "ProfileError", "RecordingError"),
    "console.extras": ("require",),
    "console.hookspecs": ("hookimpl",),
    "console.interfaces": ("FeedbackSink", "InputSource", "Mapper", "Option", "Plugin",
                           "PluginContext", "RobotBackend", "Task"),
    "console.types": ("LATCHING", "Command", "Feedback", "GestureReading", "Limits", "Mode",
                      "ModeEvent", "RobotState", "SafetyStatus", "Sample", "SHAPE_KINDS", "Shape",
                      "Snapshot",
                      "SourceHealth", "Status", "TaskSetup", "TaskStatus", "TaskView",
                      "TrialResult"),
    "console.plausibility": ("SampleBounds", "check_sample"),
    "console.scales": ("ScaleSpec",),
    "console.profiles": ("load_profile", "user_dir"),
    "console.recording": ("open_reader",),
    "console.plugins": ("registry",),
    "console.trials": ("ForceStats",),
    "console.ik": ("ArmKinematics", "IKParams", "ik_step"),
    "console.kinematics.se3": ("SE3", "SO3", "adjoint", "exp_se3", "exp_so3", "log_se3",
                               "log_so3", "matrix_from_quat", "product_of_exponentials",
                               "quat_from_matrix", "quat_multiply", "rotation_about",
                               "rotation_angle", "skew",
                               "poe_space_jacobian"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = ["__version__", *sorted(_MODULE_OF)]


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'console' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value

