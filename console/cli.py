"""The ``teleop`` command line. Heavy modules are imported inside the commands only.

Every error a user can cause exits non-zero with one clear line on stderr; invalid
profiles exit 2 with one ``FILE:LINE: message`` per problem. ``teleop run``'s exit codes
are ``RUN_EXIT_CODES``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_LATCHED, EXIT_RECORDING = 0, 1, 2, 3, 4
EXIT_SIGINT, EXIT_SIGTERM = 130, 143
"""128 + the signal's number, as a shell reports a process a signal ended."""
RUN_EXIT_CODES = f"""exit codes:
  {EXIT_OK}    success (the trial ran to its end, nothing latched)
  {EXIT_ERROR}    an error before the loop (a plugin, a device, the engine)
  {EXIT_USAGE}    a usage or profile error
  {EXIT_LATCHED}    the run ended on a latched safety fault (the report's "latched")
  {EXIT_RECORDING}    the recording failed (the report's "recording_error")
  {EXIT_SIGINT}  stopped by SIGINT (Ctrl-C)
  {EXIT_SIGTERM}  stopped by SIGTERM
SIGINT and SIGTERM stop the robot (zero command), end the trial and close the
recording complete, then print the report."""
SEED_MAX = 2**32 - 1

CORE_COMMANDS = {
    "run": "run one trial headless and print its report",
    "plugins": "list every registered plugin (nothing is instantiated)",
    "profile": "check, list or show profiles",
    "console": "the operator console (Textual dashboard, engine in its own process)",
    "report": "score recordings: the Table 6 scoreboard, phases, forces",
    "replay": "push a recording's raw inputs through a (possibly different) profile",
    "study": "run a grid of scales x seeds headless and summarise it",
}
MODULE_COMMANDS = {"console": "console.app.cli", "report": "console.report",
                   "replay": "console.replay", "study": "console.study"}
"""Commands implemented in their own module (``configure(parser)``, ``run(args)``)."""


def _add_common(p: argparse.ArgumentParser, default: object = argparse.SUPPRESS) -> None:
    """``--plugins-dir``, accepted before the subcommand and after it (a subcommand's
    default does not overwrite the value given before it)."""
    p.add_argument("--plugins-dir", default=default,
                   help="load one-off plugin .py files from this folder")


def _plugins_dir(argv: Sequence[str]) -> str | None:
    """``--plugins-dir`` wherever it is in ``argv`` (the last one wins), before parsing:
    plugin subcommands must be known to build the parser."""
    found = None
    for i, a in enumerate(argv):
        if a == "--plugins-dir" and i + 1 < len(argv):
            found = argv[i + 1]
        elif a.startswith("--plugins-dir="):
            found = a.split("=", 1)[1]
    return found


def _configure_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("--headless", action="store_true", help="no UI (the only mode of `run`)")
    p.add_argument("--profile", help="profile name or path (default: the embedded default)")
    p.add_argument("--task", help="use this task plugin instead of the profile's")
    p.add_argument("--operator", help="use this input source instead of the profile's")
    p.add_argument("--seed", type=int, help=f"session seed 0..{SEED_MAX} (default: the "
                   "profile's)")
    p.add_argument("--duration", type=float, help="stop the trial after S seconds (finite, > 0;"
                   " wall seconds with --realtime)")
    p.add_argument("--realtime", action="store_true", help="pace at wall-clock rate")
    p.add_argument("--record", metavar="PATH", help="record the session to this MCAP file")
    p.add_argument("--overwrite", action="store_true", help="let --record replace a file")
    add_foxglove_option(p)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a profile value, e.g. mapper.eps_l=4 (repeatable)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON line")


def _cmd_run(args: argparse.Namespace) -> int:
    from console.engine import run_headless
    from console.errors import UsageError
    from console.profiles import load_profile

    if args.seed is not None and not 0 <= args.seed <= SEED_MAX:
        raise UsageError(f"--seed must be an integer in 0..{SEED_MAX}, got {args.seed}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration must be a finite number of seconds > 0, got "
                         f"{args.duration}")
    foxglove = foxglove_address(args)
    profile = load_profile(args.profile, overrides=args.set, registry=args.registry)
    with _StopOnSignals() as stopped:
        report = run_headless(profile, seed=args.seed, task=args.task, operator=args.operator,
                              duration_s=args.duration, realtime=args.realtime,
                              record=args.record, registry=args.registry,
                              overwrite=args.overwrite, stop=stopped.is_set,
                              foxglove=foxglove)
    if args.json:
        print(json.dumps(report))
    else:
        for key, value in report.items():
            print(f"{key:>22}: {value}")
    return run_exit_code(report, stopped.signum)


def add_foxglove_option(p: argparse.ArgumentParser) -> None:
    """``--foxglove [HOST:PORT]``: stream live through foxglove-sdk's WebSocket server."""
    p.add_argument("--foxglove", nargs="?", const="", default=None, metavar="HOST:PORT",
                   help="stream the session live to Foxglove (foxglove-sdk's WebSocket "
                        "server; default 127.0.0.1:8765; another host only when named, "
                        "with a warning)")


def foxglove_address(args: argparse.Namespace) -> tuple[str, int] | None:
    """``--foxglove``'s (host, port), None when not given; a non-loopback host is printed
    as a warning.

    Raises:
        UsageError: a malformed address.
    """
    from console.errors import UsageError
    from console.recording.live import exposure_warning, parse_address

    if getattr(args, "foxglove", None) is None:
        return None
    try:
        host, port = parse_address(args.foxglove)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    warning = exposure_warning(host, port)
    if warning:
        print(f"teleop: {warning}", file=sys.stderr)
    return host, port


def run_exit_code(report: dict, signum: int = 0) -> int:
    """``teleop run``'s exit code for its report (``RUN_EXIT_CODES``); a stop by a signal
    wins, then a failed recording, then a latched fault."""
    if signum:
        return EXIT_SIGINT if signum == signal.SIGINT else EXIT_SIGTERM
    if report.get("recording_error"):
        return EXIT_RECORDING
    if report.get("latched"):
        return EXIT_LATCHED
    return EXIT_OK


class _StopOnSignals:
    """While entered, SIGINT and SIGTERM set a flag the engine's loop polls (``is_set``)
    instead of raising in the middle of a tick; ``signum`` is the one received. The first
    one puts the previous handlers back, so a second (Ctrl-C twice) acts as it would without
    this: it aborts the closing."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum = 0
        self._previous: dict[int, object] = {}

    def is_set(self) -> bool:
        return self.signum != 0

    def _handle(self, signum: int, frame: object) -> None:
        self.signum = signum
        self._restore()

    def __enter__(self) -> _StopOnSignals:
        if threading.current_thread() is not threading.main_thread():
            return self  # only the main thread may set handlers; signals stay as they are
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        self._restore()

    def _restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
        self._previous = {}


def _configure_plugins(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print a JSON list")


def _cmd_plugins(args: argparse.Namespace) -> int:
    reg = args.registry
    rows = [info.to_dict() for info in reg.infos()]
    if args.json:
        print(json.dumps(rows))
        return 0
    kind = None
    for row in rows:
        if row["kind"] != kind:
            kind = row["kind"]
            print(f"{kind}:")
        opts = ", ".join(o["name"] for o in row["options"])
        print(f"  {row['name']:<16} {row['description']}  [{row['package']}]"
              + (f"\n  {'':<16} options: {opts}" if opts else ""))
    return 0


def _configure_profile(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    check = sub.add_parser("check", help="validate profile files (exit 2 on any problem)")
    check.add_argument("files", nargs="+", metavar="FILE")
    sub.add_parser("list", help="list profiles (user dir first, then the examples)")
    show = sub.add_parser("show", help="print the effective profile with defaults filled in")
    show.add_argument("name", metavar="NAME")


def _cmd_profile(args: argparse.Namespace) -> int:
    from console.errors import ProfileError
    from console.profiles import list_profiles, load_profile

    if args.action == "list":
        for name, path in list_profiles():
            print(f"{name:<20} {path}")
        return 0
    if args.action == "show":
        profile = load_profile(args.name, registry=args.registry)
        print(f"# {profile.name}: {profile.path}")
        print(_to_toml(profile.effective()))
        return 0
    status = 0
    for f in args.files:
        try:
            load_profile(f if f.endswith(".toml") or "/" in f else f,
                         registry=args.registry)
            print(f"{f}: ok")
        except ProfileError as exc:
            for line in exc.problems:
                print(line, file=sys.stderr)
            status = 2
    return status


def _to_toml(data: dict, prefix: str = "") -> str:
    """A plain TOML rendering of nested dicts (for ``profile show``)."""
    scalars = {k: v for k, v in data.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    lines = []
    if prefix and (scalars or not tables):
        lines.append(f"[{prefix}]")
    for k, v in scalars.items():
        lines.append(f"{k} = {json.dumps(v)}")
    for k, v in tables.items():
        body = _to_toml(v, f"{prefix}.{k}" if prefix else k)
        lines.append(("\n" if lines else "") + body)
    return "\n".join(lines)


CORE = {
    "run": (_configure_run, _cmd_run),
    "plugins": (_configure_plugins, _cmd_plugins),
    "profile": (_configure_profile, _cmd_profile),
}


def _wanted(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names (its first word that is not ``--plugins-dir``'s)."""
    return next((a for i, a in enumerate(argv) if not a.startswith("-")
                 and (i == 0 or argv[i - 1] != "--plugins-dir")), None)


def build_parser(argv: Sequence[str], registry: object = None) -> argparse.ArgumentParser:
    """The parser; plugin subcommands (from ``registry``, loaded here when None) only when
    ``argv`` asks for one."""
    parser = argparse.ArgumentParser(
        prog="teleop", description="Operator console for motion-based robot telemanipulation.",
        epilog="Plugin packages add their own commands (listed above as declared in the "
               "`teleop.commands` entry points); `teleop plugins` lists the plugins.")
    _add_common(parser, default=None)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    wanted = _wanted(argv)
    for name, help_text in CORE_COMMANDS.items():
        extra: dict[str, Any] = {
            "epilog": RUN_EXIT_CODES, "formatter_class": argparse.RawDescriptionHelpFormatter,
        } if name == "run" else {}
        p = sub.add_parser(name, help=help_text, description=help_text, **extra)
        _add_common(p)
        if name in CORE:
            CORE[name][0](p)
        elif name == wanted:  # only the chosen command's module is imported
            try:
                importlib.import_module(MODULE_COMMANDS[name]).configure(p)
            except ModuleNotFoundError:
                pass  # reported when the command runs
    if wanted is None or wanted in CORE_COMMANDS:  # listed for --help, nothing loaded
        for name, module in _declared_commands().items():
            sub.add_parser(name, help=f"(from {module.partition('.')[0]}: "
                           f"`teleop {name} --help`)")
    else:
        if registry is None:
            from console.plugins import registry as load

            registry = load(_plugins_dir(argv))
        for name, (help_text, configure, _, pkg) in sorted(
                registry.commands.items()):  # type: ignore[attr-defined]
            p = sub.add_parser(name, help=help_text, description=help_text)
            _add_common(p)
            _plugin_command(name, pkg, "configure", configure, p)
    return parser


def _declared_commands() -> dict[str, str]:
    """The plugins' subcommands declared in the ``teleop.commands`` entry points (name ->
    the module that registers it), without importing any plugin; core names win."""
    from importlib.metadata import entry_points

    return {ep.name: ep.value for ep in sorted(entry_points(group="teleop.commands"),
                                               key=lambda ep: ep.name)
            if ep.name not in CORE_COMMANDS}


def _plugin_command(name: str, package: str, what: str, fn: object, arg: object) -> object:
    """A plugin command's ``configure(parser)`` or ``run(args)``: a ``ConsoleError`` is
    the command's own message; anything else is one line naming command and package."""
    from console.errors import ConsoleError, PluginError

    try:
        return fn(arg)  # type: ignore[operator]
    except ConsoleError:
        raise
    except Exception as exc:
        text = str(exc).strip().splitlines()
        raise PluginError(f"command {name!r} of plugin package {package!r}: {what}() raised "
                          f"{type(exc).__name__}" + (f": {text[0]}" if text else "")) from exc


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``teleop`` console script."""
    from console.errors import ConsoleError, ProfileError, UsageError

    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        reg = None
        wanted = _wanted(argv)
        if wanted is not None and wanted not in CORE_COMMANDS:
            reg = _registry(_plugins_dir(argv))
        parser = build_parser(argv, reg)
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return EXIT_USAGE
        # the one registry of this command, handed down (args.registry)
        args.registry = reg if reg is not None else _registry(args.plugins_dir)
        if args.command in CORE:
            return CORE[args.command][1](args)
        if args.command in MODULE_COMMANDS:
            try:
                module = importlib.import_module(MODULE_COMMANDS[args.command])
            except ModuleNotFoundError as exc:
                raise ConsoleError(f"`teleop {args.command}` is not available: {exc}") from None
            return int(module.run(args) or 0)
        _, _, run, pkg = args.registry.commands[args.command]
        code = _plugin_command(args.command, pkg, "run", run, args)
        return int(code) if isinstance(code, int) else 0
    except ProfileError as exc:
        for line in exc.problems:
            print(line, file=sys.stderr)
        return EXIT_USAGE
    except UsageError as exc:
        print(f"teleop: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ConsoleError as exc:
        print(f"teleop: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("teleop: interrupted", file=sys.stderr)
        return EXIT_SIGINT
    except BrokenPipeError:  # `teleop report … | head`: the reader left; that is fine
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def _registry(plugins_dir: str | None) -> object:
    """The registry for ``plugins_dir``; one warning line per skipped plugin package."""
    from console.plugins import registry

    reg = registry(plugins_dir)
    for line in reg.warnings():
        print(line, file=sys.stderr)
    return reg


if __name__ == "__main__":
    sys.exit(main())
