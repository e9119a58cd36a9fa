"""Study throughput (DESIGN.md §13): trials per minute for ``--jobs 1``, ``--jobs 2`` and
Ray on 2 CPUs (a local Ray, started before the clock runs), as ratios to ``--jobs 1``, and
Ray's scheduling overhead per trial: its wall time per trial against ``--jobs 2``'s
(the same two workers), spread over the trials.

The same small grid each time (default demo-point, ``mapper.scale=1,2``, ``SEEDS`` seeds),
into fresh folders; each executor is checked to give the same rows as ``--jobs 1``.

Run: ``.venv/bin/python bench/study.py [PROFILE] [SEEDS]``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

COLUMNS = ("overrides", "seed", "success", "touch", "time_s", "max_force_n")


def _study(out: Path, profile: str, seeds: int, executor) -> tuple[float, list[dict]]:
    from console.study import run

    args = argparse.Namespace(profile=profile, task=None, grid="mapper.scale=1,2", seeds=seeds,
                              jobs=1, out=str(out), json=True, plugins_dir=None,
                              executor="local", address=None)
    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        run(args, executor=executor)
    wall = time.perf_counter() - t0
    line = next(x for x in buf.getvalue().splitlines() if x.startswith("{"))
    return wall, [{k: r[k] for k in COLUMNS} for r in json.loads(line)["rows"]]


def main(profile: str = "demo-point", seeds: int = 4) -> dict:
    import ray

    from console.study import ProcessExecutor, RayExecutor, SerialExecutor

    root = Path(tempfile.mkdtemp(prefix="bench-study-"))
    load0 = os.getloadavg()
    trials = 2 * seeds
    res: dict = {"profile": profile, "trials": trials}
    wall1, rows1 = _study(root / "j1", profile, seeds, SerialExecutor())
    wall2, rows2 = _study(root / "j2", profile, seeds, ProcessExecutor(2))
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.pathsep.join([here, os.path.join(here, "plugins"), os.environ.get("PYTHONPATH", "")])
    t0 = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": path}})
    res["ray_start_s"] = time.perf_counter() - t0
    try:
        wall_r, rows_r = _study(root / "ray", profile, seeds, RayExecutor())
    finally:
        ray.shutdown()
    shutil.rmtree(root)
    for name, wall, rows in (("jobs1", wall1, rows1), ("jobs2", wall2, rows2),
                             ("ray", wall_r, rows_r)):
        res[f"{name}_trials_per_min"] = trials / wall * 60
        res[f"{name}_ratio_to_jobs1"] = wall1 / wall
        res[f"{name}_same_rows_as_jobs1"] = rows == rows1
    res["ray_overhead_s_per_trial_vs_jobs2"] = (wall_r - wall2) / trials
    res["load_before"], res["load_after"] = load0, os.getloadavg()
    return res


if __name__ == "__main__":
    a = sys.argv[1:]
    out = main(a[0] if a else "demo-point", int(a[1]) if len(a) > 1 else 4)
    for key, value in out.items():
        print(f"{key:>36}: {value:.4g}" if isinstance(value, float) else f"{key:>36}: {value}")
