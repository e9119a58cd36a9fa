"""``teleop calibrate``: the stand–stoop calibration walked through in the terminal.

Reads the profile's IMU input (``imu-lsl`` for live sensors; ``--simulate`` runs the
forward model of a seeded simulated wearer instead), prompts the operator to stand
still and then to stoop, checks the recording (``calibration.calibrate``), and stores
the result beside the operator's profiles (``store.calibration_path``); the ``cwr``
mapper uses it from then on. ``--show`` prints the stored calibration and its age.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from console import CalibrationError, DeviceError, PluginContext, ProfileError


def configure(p: argparse.ArgumentParser) -> None:
    """Arguments of ``teleop calibrate``."""
    p.add_argument("--profile", help="profile name or path (its IMU input is used)")
    p.add_argument("--role", help="the [input.ROLE] to calibrate (default: the first IMU one)")
    p.add_argument("--stand-s", type=float, default=3.0, help="standing-still period (s)")
    p.add_argument("--stoop-s", type=float, default=3.0, help="stoop period (s)")
    p.add_argument("--show", action="store_true", help="show the stored calibration and exit")
    p.add_argument("--simulate", action="store_true",
                   help="calibrate a simulated wearer (seeded) instead of live sensors")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated wearer")
    p.add_argument("--sim-stoop-deg", type=float, default=40.0,
                   help="stoop depth of the simulated wearer (deg)")


def _say(msg: str) -> None:
    print(msg, flush=True)


def _imu_role(profile, role: str | None) -> tuple[str, str, dict]:
    for name, spec in profile.inputs.items():
        if (role is None and spec.plugin in ("imu-lsl", "imu-sim")) or name == role:
            return name, spec.plugin, dict(spec.options)
    raise ProfileError([f"{profile.path or profile.name}: no IMU input"
                        f"{' named ' + repr(role) if role else ''} (want an [input.ROLE] with "
                        "plugin = \"imu-lsl\" or \"imu-sim\")"])


def _record_live(opts: dict, role: str, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    from teleop_imu.lsl import ImuLslSource

    src = ImuLslSource(opts, PluginContext(role=role))
    src.open()
    try:
        quats: list[np.ndarray] = []
        gyros: list[np.ndarray] = []
        t_end = time.monotonic() + seconds
        first = time.monotonic() + 5.0
        while time.monotonic() < t_end or (not quats and time.monotonic() < first):
            s = src.read(time.monotonic_ns())
            if s is not None:
                if not s.valid:
                    raise CalibrationError(f"{role}: bad IMU reading during calibration: "
                                           f"{s.reason}")
                quats.append(np.asarray(s.values["quat"]))
                gyros.append(np.asarray(s.values["gyro"]))
            time.sleep(0.002)
        if not quats:
            h = src.health(time.monotonic_ns())
            raise DeviceError(f"{role}: no IMU data from LSL stream {opts.get('stream')!r}"
                              f" ({h.error or 'not connected'})")
        return np.array(quats), np.array(gyros)
    finally:
        src.close()


def run(args: argparse.Namespace) -> int:
    """Walk the operator through stand–stoop, check it, store it; exit code."""
    from console import load_profile, user_dir
    from teleop_imu import body, calibration, store

    profile = load_profile(args.profile)
    path = store.calibration_path(user_dir(), profile.name)
    if args.show:
        cal = store.load(path)
        age = store.describe_age(store.age_s(cal))
        _say(f"{path}: made {cal.created or '?'} ({age} ago); stoop {cal.stoop_deg:.1f}°, "
             f"stand spread {cal.still_deg:.2f}°, stoop axis tilt {cal.axis_tilt_deg:.1f}°")
        return 0
    role, plugin, opts = _imu_role(profile, args.role)
    if args.stand_s <= 0 or args.stoop_s <= 0:
        raise CalibrationError("--stand-s and --stoop-s must be > 0")
    _say(f"Calibrating [input.{role}] ({plugin}) for profile {profile.name!r}.")
    _say(f"1/2  Stand still, facing forward, arms hanging: {args.stand_s:g} s ...")
    if args.simulate or plugin == "imu-sim":
        rng = np.random.default_rng(args.seed)
        mount = body.perturbed_mount(rng, 12.0)
        rec = body.stand_stoop(mount, float(rng.uniform(-np.pi, np.pi)), stand_s=args.stand_s,
                               stoop_s=args.stoop_s, stoop_deg=args.sim_stoop_deg, rng=rng,
                               gyro_noise=0.005, orient_noise_deg=0.2)
        stand_q, stand_g, stoop_q = rec["stand_quat"], rec["stand_gyro"], rec["stoop_quat"]
        _say(f"2/2  Bend forward at the hips (about 40°) and come back up: {args.stoop_s:g} s")
    else:
        stand_q, stand_g = _record_live(opts, role, args.stand_s)
        _say(f"2/2  Bend forward at the hips (about 40°) and come back up: {args.stoop_s:g} s")
        stoop_q, _ = _record_live(opts, role, args.stoop_s)
    cal = calibration.calibrate(stand_q, stand_g, stoop_q, body.nominal_up_axes(),
                                nominal_forward=body.NOMINAL_MOUNT[0][:, 0])
    store.save(path, cal)
    _say(f"Calibrated: stoop {cal.stoop_deg:.1f}°, stand spread {cal.still_deg:.2f}°, "
         f"stoop axis {cal.axis_tilt_deg:.1f}° from horizontal.")
    _say(f"Stored {path}; the cwr mapper of profile {profile.name!r} uses it from now on.")
    return 0


if __name__ == "__main__":  # pragma: no cover
    parser = argparse.ArgumentParser()
    configure(parser)
    sys.exit(run(parser.parse_args()))
