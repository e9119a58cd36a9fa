"""Hangs in a real-time loop: how soon the watchdog holds the robot, and how soon the run ends.

For each stage (mapper, input source, backend step, task update) and each way of hanging
(``once``: one call sleeps 1 s; ``every``: every call from the 25th on sleeps 50 ms), N
real-time trials (``Session.run`` as ``teleop run --realtime``) on the point backend (and,
with ``--mujoco``, the MuJoCo arm): p50 / p99 / max of hang start -> ``backend.hold()``,
hang start -> commanded twist zero, the watchdog's latch -> ``run`` returned; and whether
any non-zero twist was sent after the hold. Targets (DESIGN.md §15): hold ≤ 100 ms (p99),
exit ≤ 1 s of the latch. Not part of ``make test`` (minutes); the machine's load is printed.
Run: .venv/bin/python bench/hangs.py [--trials 50] [--mujoco]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.faults.harness import STAGES, hang_trial, plugins_dir  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--mujoco", action="store_true", help="also the MuJoCo arm (slower)")
    args = ap.parse_args()
    folder = plugins_dir(Path(tempfile.mkdtemp()))
    print(f"load before: {os.getloadavg()[0]:.2f} (1-min average) on {os.cpu_count()} cores")
    backends = ["point", "mujoco"] if args.mujoco else ["point"]
    worst = {"to_hold": 0.0, "to_exit": 0.0}
    for backend in backends:
        for stage in STAGES:
            for how, hang_s in (("once", 1.0), ("every", 0.05)):
                rows = [hang_trial(stage, how, folder, backend=backend, hang_s=hang_s)
                        for _ in range(args.trials)]
                seen = [r for r in rows if "to_hold" in r]
                line = f"{backend:<6} {stage:<7} {how:<5} held {len(seen)}/{len(rows)}"
                for key in ("to_hold", "to_zero", "to_exit"):
                    v = np.array([r[key] for r in seen]) if seen else np.array([np.nan])
                    line += (f" | {key} p50 {np.percentile(v, 50):6.1f} p99 "
                             f"{np.percentile(v, 99):6.1f} max {v.max():6.1f} ms")
                    if key in worst and seen:
                        worst[key] = max(worst[key], float(np.percentile(v, 99)))
                moved = max([r["moved_after_hold"] for r in seen], default=0.0)
                print(line + f" | moved after hold {moved:g} m/s", flush=True)
                others = {r["reason"][:60] for r in rows if "to_hold" not in r}
                if others:
                    print(f"       not held by the watchdog: {sorted(others)}")
    print(f"worst p99: hold {worst['to_hold']:.1f} ms (target ≤ 100), exit after the latch "
          f"{worst['to_exit']:.1f} ms (target ≤ 1000)")
    print(f"load after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
