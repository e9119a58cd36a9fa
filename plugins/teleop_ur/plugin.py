"""Hook implementations: the ``ur-rtde`` backend and the ``teleop ur-sim`` command.

``ur_rtde`` is imported only when the backend is opened."""

from __future__ import annotations

from console import hookimpl


@hookimpl
def register_robot_backends(register):
    """The ``ur-rtde`` backend."""
    from teleop_ur.backend import UrRtdeBackend

    register(UrRtdeBackend)


@hookimpl
def register_cli_commands(register):
    """``teleop ur-sim``."""
    from teleop_ur import cli

    register("ur-sim", "run a local UR e-Series controller simulator (RTDE, dashboard, "
             "script ports) on the MuJoCo arm", cli.configure, cli.run)
