"""``teleop ur-sim``: run the local UR controller simulator until interrupted (or for
``--duration`` seconds). Scheduled faults (``--fault estop@2.5``) are raised at those
times; the dashboard's ``sim ...`` commands raise them at any time."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

from console import ConsoleError

FAULTS = ("protective_stop", "estop", "drop_link", "stall")


def _version(text: str) -> tuple[int, int, int, int]:
    parts = [int(p) for p in text.split(".")]
    if not 2 <= len(parts) <= 4:
        raise argparse.ArgumentTypeError(f"--version {text!r}: expected MAJOR.MINOR[.BUGFIX"
                                         "[.BUILD]]")
    return (*parts, 0, 0)[:4]  # type: ignore[return-value]


def _fault(text: str) -> tuple[str, float]:
    kind, _, at = text.partition("@")
    if kind not in FAULTS or not at:
        raise argparse.ArgumentTypeError(f"--fault {text!r}: expected KIND@SECONDS with KIND "
                                         f"one of {', '.join(FAULTS)}")
    return kind, float(at)


def configure(parser: argparse.ArgumentParser) -> None:
    """The simulator's address, ports, controller and faults."""
    from teleop_ur.sim import PORTS

    parser.add_argument("--host", default="127.0.0.1",
                        help="loopback address to bind (127.0.0.1, 127.0.0.2, ...)")
    for name, port in PORTS.items():
        parser.add_argument(f"--{name}-port", type=int, default=port,
                            help=f"{name} port (default {port})")
    parser.add_argument("--version", type=_version, default=(5, 11, 1, 108318),
                        help="controller (PolyScope) version, e.g. 5.11.1 (default)")
    parser.add_argument("--local-control", action="store_true",
                        help="the robot is in local control (not remote)")
    parser.add_argument("--protective-stop-n", type=float, default=150.0,
                        help="TCP force that protective-stops the arm (N, default 150)")
    parser.add_argument("--fault", type=_fault, action="append", default=[],
                        help="raise a fault at a time: KIND@SECONDS, KIND one of "
                             f"{', '.join(FAULTS)} (stall lasts 1 s); repeatable")
    parser.add_argument("--duration", type=float, default=None,
                        help="stop after this many seconds (default: until Ctrl-C / SIGTERM)")


def run(args: argparse.Namespace) -> int:
    """Run until the duration ends or a signal arrives; 0 on a clean stop."""
    from teleop_ur.sim import PORTS, UrSim

    host = args.host
    if not host.startswith("127."):
        raise ConsoleError(f"ur-sim --host {host}: the simulator binds loopback addresses only "
                           "(127.0.0.0/8)")
    ports = {name: getattr(args, f"{name}_port") for name in PORTS}
    sim = UrSim(host, ports, version=args.version, remote_control=not args.local_control,
                protective_stop_n=args.protective_stop_n)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    sim.start()
    try:
        major, minor, bugfix, _ = args.version
        print(f"ur-sim: UR controller {major}.{minor}.{bugfix} on {host} (dashboard "
              f"{ports['dashboard']}, RTDE {ports['rtde']}, script {ports['primary']}-"
              f"{ports['realtime']})", flush=True)
        t0 = time.monotonic()
        pending = sorted(args.fault, key=lambda f: f[1])
        while not done.is_set():
            elapsed = time.monotonic() - t0
            while pending and pending[0][1] <= elapsed:
                kind, _ = pending.pop(0)
                getattr(sim, kind)(*((1.0,) if kind == "stall" else ()))
                print(f"ur-sim: {kind} at {elapsed:.3f} s", flush=True)
            if args.duration is not None and elapsed >= args.duration:
                break
            done.wait(0.005)
    finally:
        sim.stop()
    for line in sim.log:
        print(f"ur-sim: {line}", file=sys.stderr)
    return 0
