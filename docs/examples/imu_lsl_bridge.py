"""Republish Yost Labs' LSL app stream in the layout ``imu-lsl`` reads, with metadata.

Yost's app (App-YostMiniWireless2LSL, ``yost3sLSL.py``), run with the streaming slots
``READ_TARED_ORIENTATION_AS_QUAT,READ_CORRECTED_GYROSCOPE_VECTOR`` for the sensors
on the pelvis, upper arm and forearm (in that order), sends per sensor
``qx qy qz qw gx gy gz`` (quaternion scalar last, gyro rad/s), no channel metadata, and
stamps each sample with the sensor's own clock. This bridge republishes every sample as
``qw qx qy qz gx gy gz`` per sensor with XDF MoCap ``<desc><channels>`` metadata (type,
unit, segment in ``<object>``), stamped on arrival with this machine's ``local_clock()``,
so ``imu-lsl`` reads it with its defaults (``layout = "metadata"``).

    python docs/examples/imu_lsl_bridge.py --input YostSens --output teleop-imu

Only pylsl is needed. ``--seconds`` stops it after that long (0: run until Ctrl-C).
"""

from __future__ import annotations

import argparse
import math
import time

import pylsl

SEGMENTS = ("pelvis", "upper_arm", "forearm")
IN_ORDER = ("qx", "qy", "qz", "qw", "gx", "gy", "gz")    # Yost: x y z w, rad/s
OUT = (("qw", "OrientationA", "normalized"), ("qx", "OrientationB", "normalized"),
       ("qy", "OrientationC", "normalized"), ("qz", "OrientationD", "normalized"),
       ("gx", "AngularVelocityX", "rad/s"), ("gy", "AngularVelocityY", "rad/s"),
       ("gz", "AngularVelocityZ", "rad/s"))
CHANNELS = len(SEGMENTS) * len(OUT)


def outlet_info(name: str, rate_hz: float, source_id: str) -> pylsl.StreamInfo:
    """The republished stream's header: 21 float channels described channel by channel."""
    info = pylsl.StreamInfo(name, "MoCap", CHANNELS, rate_hz, "float32", source_id)
    chans = info.desc().append_child("channels")
    for seg in SEGMENTS:
        for comp, kind, unit in OUT:
            ch = chans.append_child("channel")
            ch.append_child_value("label", f"{seg}_{comp}")
            ch.append_child_value("type", kind)
            ch.append_child_value("unit", unit)
            ch.append_child_value("object", seg)
    info.desc().append_child("acquisition").append_child_value("manufacturer", "Yost Labs")
    return info


def reorder(row: list[float]) -> list[float]:
    """One Yost row -> the published row (per sensor ``qw qx qy qz gx gy gz``)."""
    out = []
    for k in range(len(SEGMENTS)):
        sensor = dict(zip(IN_ORDER, row[7 * k:7 * k + 7], strict=True))
        out += [sensor[comp] for comp, _, _ in OUT]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--input", default="YostSens", help="name of Yost's LSL stream")
    p.add_argument("--output", default="teleop-imu", help="name of the republished stream")
    p.add_argument("--seconds", type=float, default=0.0, help="stop after (s); 0 = never")
    p.add_argument("--timeout", type=float, default=10.0, help="wait for the input (s)")
    args = p.parse_args(argv)
    found = pylsl.resolve_byprop("name", args.input, 1, args.timeout)
    if not found:
        print(f"bridge: no LSL stream named {args.input!r} within {args.timeout:g} s")
        return 1
    if found[0].channel_count() != CHANNELS:
        print(f"bridge: {args.input!r} has {found[0].channel_count()} channels, expected "
              f"{CHANNELS} (3 sensors x qx qy qz qw gx gy gz)")
        return 1
    inlet = pylsl.StreamInlet(found[0], max_buflen=2)
    outlet = pylsl.StreamOutlet(outlet_info(args.output, found[0].nominal_srate(),
                                            f"bridge-{found[0].source_id()}"))
    print("ready", flush=True)
    end = time.monotonic() + args.seconds if args.seconds > 0 else math.inf
    try:
        while time.monotonic() < end:
            rows, _ = inlet.pull_chunk(timeout=0.05)   # the sensor-clock stamps are dropped
            for row in rows:
                outlet.push_sample(reorder(row))       # stamped now, on local_clock()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
