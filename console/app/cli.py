"""``teleop console [--profile P] [--record/--no-record] [--viewer] [--seed N]``.

``configure(parser)`` adds the options, ``run(args)`` starts the dashboard with the engine
in its own OS process and returns the exit code: 0, or 2 when the profile is invalid
(its ``FILE:LINE`` problems are shown on screen and printed again on exit). Textual is
imported only in ``run`` so that ``teleop --help`` stays light.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import threading
import time
from typing import Any


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``console`` subcommand's options to ``parser``."""
    parser.add_argument("--profile", metavar="P", default=None,
                        help="profile name or .toml path (default: the embedded default, "
                             "the Leap scheme on the MuJoCo arm when installed)")
    parser.add_argument("--record", action=argparse.BooleanOptionalAction, default=True,
                        help="record the session to MCAP in the user's recordings/ folder "
                             "(default: on)")
    from console.cli import add_foxglove_option

    add_foxglove_option(parser)
    parser.add_argument("--viewer", action="store_true",
                        help="also open MuJoCo's passive viewer (needs a display)")
    parser.add_argument("--seed", type=int, default=None,
                        help="session seed (default: the profile's engine.seed)")


def display_available() -> tuple[bool, str]:
    """Whether a GUI window can open here, and why not ("" when it can)."""
    if sys.platform in ("darwin", "win32"):
        return True, ""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return True, ""
    return False, "no display (DISPLAY and WAYLAND_DISPLAY are unset)"


def viewer_request(wanted: bool) -> tuple[bool, str]:
    """(ask the engine for the viewer?, a message for the operator or "")."""
    if not wanted:
        return False, ""
    ok, why = display_available()
    if not ok:
        return False, f"--viewer: {why}; starting the console without MuJoCo's viewer"
    return True, ""


HANGUP_GRACE_S = 5.0
"""How long the dashboard has to quit by itself after its terminal hung up (s)."""


def _end_after_hangup(app: Any, fd: int) -> None:
    """Backstop of ``check_terminal``: the terminal hung up and the dashboard has not
    quit ``HANGUP_GRACE_S`` later (its event loop starved by a dead terminal's input, or
    its own quit stuck): close the engine, which holds the robot and finishes the
    recording (a close the dashboard began is waited for), and exit 129."""
    from console.app.app import HANGUP_EXIT, TERMINAL_CHECK_S

    while os.isatty(fd):
        time.sleep(TERMINAL_CHECK_S)
    time.sleep(HANGUP_GRACE_S)
    handle = app.handle or app.closing
    if handle is not None:
        handle.close()
    os._exit(HANGUP_EXIT)


def run(args: argparse.Namespace) -> int:
    """Run the dashboard until the operator quits; the exit code."""
    from console.app.app import create_app
    from console.cli import foxglove_address

    foxglove = foxglove_address(args)
    viewer, note = viewer_request(bool(getattr(args, "viewer", False)))
    if note:
        print(f"teleop console: {note}", file=sys.stderr)
    app = create_app(args.profile, engine="process", seed=args.seed,
                     record=True if args.record else None, viewer=viewer,
                     registry=getattr(args, "registry", None), foxglove=foxglove)
    if sys.stdin.isatty():
        threading.Thread(target=_end_after_hangup, args=(app, sys.stdin.fileno()),
                         name="terminal-backstop", daemon=True).start()
    app.run()
    with contextlib.suppress(OSError):  # a terminal that hung up reads nothing
        for line in app.recording_summary():
            print(f"teleop console: {line}", flush=True)
    if app.problems:
        print(f"teleop console: {app.profile_source}: invalid profile; nothing was started",
              file=sys.stderr)
        for problem in app.problems:
            print(problem, file=sys.stderr)
        return 2
    return int(app.return_code or 0)
