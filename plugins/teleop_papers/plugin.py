"""Hook implementations: the ``teleop reproduce`` command."""

from __future__ import annotations

from console import hookimpl


@hookimpl
def register_cli_commands(register):
    """``teleop reproduce``."""
    from teleop_papers import reproduce

    register("reproduce", "run the papers' studies (IMU-CWR Tables 4-6, Leap Fig. 11) and "
             "write DIR/REPORT.md with the paper's figures, ours and a verdict, plus PNGs",
             reproduce.configure, reproduce.run)
