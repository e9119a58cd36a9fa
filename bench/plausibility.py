"""Benchmark: ``check_sample`` per source sample, as a share of the 500 Hz tick.

The samples are real: a few seconds of ``demo-imu`` (imu-sim) and ``demo-leap`` (leap-sim)
run headless and recorded; every valid sample is checked against its source's bounds and
its predecessor, as the engine does every tick. Exit code 1 when a call costs more than
1 % of the tick (20 µs of CPU time; the wall time, which a loaded host inflates, is shown
beside it).

    .venv/bin/python bench/plausibility.py [--repeat 20]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from console import check_sample, load_profile
from console.engine import run_headless
from console.plugins import registry
from console.recording import open_reader

TICK_S = 0.002
TARGET = 0.01
"""At most this share of the tick per call."""


def _samples(name: str, seconds: float, overrides: list[str]) -> tuple[type, list]:
    profile = load_profile(name, overrides=overrides)
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "run.mcap"
        run_headless(profile, seed=1, record=out, duration_s=seconds)
        role, spec = next(iter(profile.inputs.items()))
        samples = [s for _, s in open_reader(out).samples(role) if s.valid]
    return registry().get("input", spec.plugin), samples


def _time(cls: type, samples: list, repeat: int) -> tuple[float, float]:
    """(CPU, wall) seconds per call; on a loaded host the wall time includes waiting for
    a core, the CPU time does not."""
    bounds = cls.bounds
    pairs = list(zip([None, *samples[:-1]], samples, strict=True))
    for previous, sample in pairs:  # warm-up, and every one must pass
        assert check_sample(sample, bounds, previous) == ""
    c0, t0 = time.thread_time(), time.perf_counter()
    for _ in range(repeat):
        for previous, sample in pairs:
            check_sample(sample, bounds, previous)
    n = repeat * len(pairs)
    return (time.thread_time() - c0) / n, (time.perf_counter() - t0) / n


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="passes over the samples")
    args = ap.parse_args(argv)
    ok = True
    for label, name, overrides in (("imu (imu-sim)", "demo-imu", ["input.arm.calibrate=false"]),
                                   ("hands (leap-sim)", "demo-leap", [])):
        cls, samples = _samples(name, 4.0, overrides)
        keys = max(len(s.values) for s in samples)
        cpu, wall = _time(cls, samples, args.repeat)
        share = cpu / TICK_S
        ok &= share <= TARGET
        print(f"{label}: {len(samples)} samples (up to {keys} keys): {cpu * 1e6:.2f} us CPU "
              f"per check_sample = {100 * share:.2f} % of the {TICK_S * 1e3:g} ms tick "
              f"(target <= {100 * TARGET:g} %); wall {wall * 1e6:.2f} us")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
