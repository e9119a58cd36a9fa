"""Optional libraries a plugin imports when it is used, with the install line when missing."""

from __future__ import annotations

import importlib
from types import ModuleType

from console.errors import PluginError


def require(module: str, install: str) -> ModuleType:
    """Import ``module`` (dotted name), or raise one clear line naming what installs it.

    Args:
        module: e.g. ``"mujoco"`` or ``"sklearn.mixture"``.
        install: the ``pip install`` argument that brings it, e.g. ``"teleop-console[mujoco]"``.

    Raises:
        PluginError: ``module`` (or a package it needs) is not installed.
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        missing = exc.name or module
        needed = "" if missing == module else f" (needed for {module})"
        raise PluginError(f"{missing} is not installed{needed}: pip install '{install}'",
                          title="missing extra") from None
