"""``teleop study``: a grid of profile values × seeds, headless, resumable (DESIGN.md §13).

``teleop study --profile P --task T --grid "mapper.eps_a=5,6 mapper.eps_l=3,4,5,6"
--seeds N [--jobs J] [--out DIR]`` runs every grid point for seeds ``0..N-1``, writes one
recording per trial into DIR, skips trials whose recording is already complete (so an
interrupted study resumes where it stopped), and writes ``summary.json`` and
``summary.csv`` with the paper's Table 6 columns (ratio, trial, touch, boundary, time,
best marked ``*`` per ratio) plus per-ratio aggregates.

Trials go through an executor seam (``Executor.run(specs) -> iterator of (spec,
outcome)``): ``SerialExecutor`` in this process, ``ProcessExecutor`` with ``--jobs J``
local processes, ``RayExecutor`` with ``--executor ray [--address auto|HOST:PORT]`` on a
Ray cluster (extra ``teleop-console[ray]``). A trial is a pure function of its
``TrialSpec`` (profile, overrides, task, seed, output path) returning a JSON-ready dict, so
an executor only ships specs and collects dicts; every executor gives the same rows.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import itertools
import json
import multiprocessing as mp
import os
import re
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

from console.errors import ConsoleError, UsageError


@dataclass(frozen=True)
class TrialSpec:
    """One trial of a study: everything a worker needs (picklable, JSON-able).

    Attributes:
        profile: profile name or path. task: task plugin (None = the profile's).
        overrides: ``section.key=value`` strings of this grid point.
        seed: session seed. path: the recording to write.
        plugins_dir: extra one-off plugin folder, if any.
    """

    profile: str
    task: str | None
    overrides: tuple[str, ...]
    seed: int
    path: str
    plugins_dir: str | None = None

    @property
    def label(self) -> str:
        """The grid point as ``key=value`` pairs (keys without their section)."""
        parts = []
        for o in self.overrides:
            key, _, value = o.partition("=")
            parts.append(f"{key.rsplit('.', 1)[-1]}={value}")
        return " ".join(parts) or "profile"


_BOUNDARY: dict[object, str] = {True: "Out", False: "In"}
"""The table's boundary column from a result's ``boundary_violation`` (else empty)."""


def run_trial(spec: TrialSpec) -> dict[str, Any]:
    """Run one trial headless and record it; ``{"error": ...}`` instead of raising."""
    from console.engine import run_headless
    from console.profiles import load_profile

    try:
        profile = load_profile(spec.profile, overrides=list(spec.overrides),
                               plugins_dir=spec.plugins_dir)
        tmp = Path(spec.path).with_suffix(".partial.mcap")
        tmp.unlink(missing_ok=True)  # this study's own leftover of a killed run (or a link)
        result = run_headless(profile, seed=spec.seed, task=spec.task, record=tmp,
                              plugins_dir=spec.plugins_dir)
        tmp.replace(spec.path)  # complete recordings only ever carry the final name
        result["recording"] = spec.path
        return result
    except ConsoleError as exc:
        return {"error": str(exc)}
    except Exception as exc:  # noqa: BLE001 - one bad trial must not end the study
        return {"error": f"{type(exc).__name__}: {exc}"}


class Executor(Protocol):
    """Runs trials; yields (spec, outcome) as they finish (any order)."""

    def run(self, specs: list[TrialSpec]) -> Iterator[tuple[TrialSpec, dict[str, Any]]]:
        """Run every spec."""
        ...


class SerialExecutor:
    """One trial after the other, in this process."""

    def run(self, specs: list[TrialSpec]) -> Iterator[tuple[TrialSpec, dict[str, Any]]]:
        for spec in specs:
            yield spec, run_trial(spec)


class ProcessExecutor:
    """``jobs`` local worker processes (spawned: no inherited simulator state)."""

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs

    def run(self, specs: list[TrialSpec]) -> Iterator[tuple[TrialSpec, dict[str, Any]]]:
        ctx = mp.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx) as pool:
            futures = {pool.submit(run_trial, s): s for s in specs}
            for fut in cf.as_completed(futures):
                spec = futures[fut]
                try:
                    yield spec, fut.result()
                except Exception as exc:  # noqa: BLE001 - a dead worker is one failed trial
                    yield spec, {"error": f"worker failed: {type(exc).__name__}: {exc}"}


class RayExecutor:
    """Each trial a Ray task (one CPU) on the cluster at ``address`` (``"auto"``: the one
    this machine belongs to; ``HOST:PORT``; None: ``RAY_ADDRESS`` or a local Ray); an
    already initialised Ray is used as it is. A task whose worker is lost (killed, its
    node gone) runs once more; its outcome then says so in ``retried``, and a second loss
    is the trial's error.
    """

    RETRIES = 1

    def __init__(self, address: str | None = None) -> None:
        self.address = address

    def run(self, specs: list[TrialSpec]) -> Iterator[tuple[TrialSpec, dict[str, Any]]]:
        from console.extras import require

        ray = require("ray", "teleop-console[ray]")
        if not ray.is_initialized():
            try:
                ray.init(address=self.address, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise UsageError(f"--address {self.address or '(local)'}: cannot reach a "
                                 f"Ray cluster: {exc}") from None
        # retries are ours (max_retries=0), so the summary knows which trial was retried
        task = ray.remote(num_cpus=1, max_retries=0)(run_trial)
        pending = {task.remote(s): (s, 0, "") for s in specs}
        while pending:
            [ref], _ = ray.wait(list(pending), num_returns=1)
            spec, tries, lost = pending.pop(ref)
            try:
                outcome = dict(ray.get(ref))
            except ray.exceptions.RayError as exc:
                why = f"worker lost: {type(exc).__name__}: {str(exc).splitlines()[0][:160]}"
                if tries < self.RETRIES:
                    pending[task.remote(spec)] = (spec, tries + 1, why)
                    continue
                outcome = {"error": f"{why} (retried {tries} time{'s' * (tries != 1)})"}
            if lost:
                outcome["retried"] = lost
            yield spec, outcome


def parse_grid(text: str) -> list[tuple[str, ...]]:
    """``"a.x=1,2 b.y=3"`` -> every combination as override tuples, in grid order.

    Raises:
        UsageError: an item is not ``SECTION.KEY=V1,V2,…`` or a key repeats.
    """
    axes: list[list[str]] = []
    keys: list[str] = []
    for item in text.split():
        key, sep, values = item.partition("=")
        vals = [v for v in values.split(",") if v != ""]
        if not sep or "." not in key or not vals:
            raise UsageError(f"--grid item {item!r}: expected SECTION.KEY=V1,V2,… "
                             "(e.g. mapper.eps_l=3,4,5)")
        if key in keys:
            raise UsageError(f"--grid names {key!r} twice")
        keys.append(key)
        axes.append([f"{key}={v}" for v in vals])
    return [tuple(c) for c in itertools.product(*axes)] if axes else [()]


def _slug(overrides: tuple[str, ...], seed: int) -> str:
    body = "_".join(re.sub(r"[^A-Za-z0-9.=-]+", "-", o) for o in overrides) or "profile"
    return f"{body}_seed{seed}"


def plan(profile: str, task: str | None, grid: str, seeds: int, out: Path,
         plugins_dir: str | None = None) -> list[TrialSpec]:
    """Every trial of the study, in grid × seed order."""
    if seeds < 1:
        raise UsageError(f"--seeds must be >= 1, got {seeds}")
    return [TrialSpec(profile, task, combo, seed, str(out / f"{_slug(combo, seed)}.mcap"),
                      plugins_dir)
            for combo in parse_grid(grid) for seed in range(seeds)]


def recorded_outcome(path: str | Path) -> dict[str, Any] | None:
    """The result of a complete recording (resume), or None when it must be run again."""
    from console.recording import open_reader

    p = Path(path)
    if not p.exists():
        return None
    try:
        rec = open_reader(p)
    except ConsoleError:
        return None
    results = rec.results()
    if not rec.complete or not results:
        return None
    r = dict(results[-1])
    r["recording"] = str(p)
    r["resumed"] = True
    return r


ROW_FIELDS = ("ratio", "overrides", "seed", "trial", "success", "touch", "boundary", "time",
              "time_s", "max_force_n", "time_over_threshold_s", "force_stops", "best",
              "recording", "error", "retried")


def summarise(specs: list[TrialSpec], outcomes: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Table 6 rows (best per ratio marked) and per-ratio aggregates."""
    from console.report import _mmss

    rows = []
    for i, spec in enumerate(specs):
        o = outcomes.get(spec.path, {"error": "not run"})
        t = o.get("total_time_s")
        rows.append({
            "ratio": o.get("scale", "") or spec.label, "overrides": " ".join(spec.overrides),
            "seed": spec.seed, "trial": i + 1, "success": o.get("success"),
            "touch": o.get("touch_violations"),
            "boundary": _BOUNDARY.get(o.get("boundary_violation"), ""),
            "time": _mmss(t) if t is not None else "", "time_s": t,
            "max_force_n": o.get("max_force_n"),
            "time_over_threshold_s": o.get("time_over_threshold_s"),
            "force_stops": o.get("force_stops"), "best": "",
            "recording": o.get("recording", spec.path), "error": o.get("error", ""),
            "retried": o.get("retried", ""),
        })
    by: dict[str, list[dict]] = {}
    for r in rows:
        by.setdefault(r["overrides"], []).append(r)
    aggregates = []
    for key, group in by.items():
        ok = [r for r in group if r["success"] is True and r["time_s"] is not None]
        if ok:
            min(ok, key=lambda r: ((r["touch"] or 0) + (r["boundary"] == "Out"),
                                   r["time_s"]))["best"] = "*"
        n = len(group)
        done = [r for r in group if not r["error"]]
        aggregates.append({
            "ratio": group[0]["ratio"], "overrides": key, "trials": n,
            "errors": n - len(done),
            "success_rate": sum(r["success"] is True for r in done) / len(done) if done else None,
            "mean_touch": (sum(r["touch"] or 0 for r in done) / len(done)) if done else None,
            "boundary_rate": (sum(r["boundary"] == "Out" for r in done) / len(done)
                              if done else None),
            "mean_time_s": (sum(r["time_s"] for r in ok) / len(ok)) if ok else None,
        })
    return {"rows": rows, "by_ratio": aggregates}


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``teleop study`` arguments."""
    parser.add_argument("--profile", required=True, help="profile name or path")
    parser.add_argument("--task", help="task plugin (default: the profile's)")
    parser.add_argument("--grid", default="", metavar='"SEC.KEY=V1,V2 …"',
                        help='values to sweep, e.g. "mapper.eps_a=5,6 mapper.eps_l=3,4,5,6"')
    parser.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1 per grid point")
    parser.add_argument("--jobs", type=int, default=1, help="local worker processes")
    parser.add_argument("--executor", choices=("local", "ray"), default="local",
                        help="local: --jobs processes here; ray: a Ray cluster "
                             "(teleop-console[ray]), one CPU per trial")
    parser.add_argument("--address", default=None, metavar="auto|HOST:PORT",
                        help="with --executor ray: the cluster (auto: the one this machine "
                             "joined with `ray start`; default: RAY_ADDRESS or a local Ray)")
    parser.add_argument("--out", help="output folder (default: study-PROFILE)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace, executor: Executor | None = None) -> int:
    """Run (or resume) the study; exit 1 when a trial failed, else 0."""
    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    kind = getattr(args, "executor", "local")
    if getattr(args, "address", None) and kind != "ray":
        raise UsageError("--address needs --executor ray")
    from console.profiles import load_profile

    # fail early; the trials (maybe in other processes) load the same plugins_dir
    checked = load_profile(args.profile, plugins_dir=getattr(args, "plugins_dir", None),
                           registry=getattr(args, "registry", None))
    out = Path(args.out or f"study-{Path(args.profile).stem}")
    _output_folder(out)
    specs = plan(args.profile, args.task, args.grid, args.seeds, out, checked.plugins_dir)
    outcomes: dict[str, dict[str, Any]] = {}
    todo = []
    for s in specs:
        done = recorded_outcome(s.path)
        if done is None:
            todo.append(s)
        else:
            outcomes[s.path] = done
    progress = _Progress(len(specs), len(specs) - len(todo))
    ex = executor or (RayExecutor(getattr(args, "address", None)) if kind == "ray" else
                      ProcessExecutor(args.jobs) if args.jobs > 1 else SerialExecutor())
    for spec, outcome in ex.run(todo):
        outcomes[spec.path] = outcome
        progress.step(spec, outcome)
        _write(out, args, specs, outcomes)  # the summary is current after every trial
    progress.done()
    summary = _write(out, args, specs, outcomes)
    if args.json:
        print(json.dumps(summary))
    else:
        print(_table(summary))
        print(f"summary: {out / 'summary.json'}, {out / 'summary.csv'}")
    return 1 if any(r["error"] for r in summary["rows"]) else 0


def _output_folder(out: Path) -> None:
    """Create ``out`` (and its parents) or say in one line why it cannot be the output."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot create the folder: {exc.strerror or exc}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise UsageError(f"--out {out}: the folder is not writable")


def _write(out: Path, args: argparse.Namespace, specs: list[TrialSpec],
           outcomes: dict[str, dict[str, Any]]) -> dict[str, Any]:
    summary = {"profile": args.profile, "task": args.task, "grid": args.grid,
               "seeds": args.seeds, **summarise(specs, outcomes),
               "specs": [asdict(s) for s in specs]}
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=1))
    tmp.replace(out / "summary.json")
    with open(out / "summary.csv.tmp", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=ROW_FIELDS)
        w.writeheader()
        for r in summary["rows"]:
            w.writerow(r)
    (out / "summary.csv.tmp").replace(out / "summary.csv")
    return summary


def _table(summary: dict[str, Any]) -> str:
    lines = ["ratio     seed  touch  boundary  time      success  grid point"]
    for r in summary["rows"]:
        succ = {True: "yes", False: "no"}.get(r["success"], "-")
        lines.append(f"{r['ratio'] or '-':<9} {r['seed']:<5} "
                     f"{'-' if r['touch'] is None else r['touch']:<6} {r['boundary'] or '-':<9} "
                     f"{(r['time'] or '-') + r['best']:<9} {succ:<8} {r['overrides']}"
                     + (f"  ERROR {r['error']}" if r["error"] else "")
                     + (f"  RETRIED ({r['retried']})" if r.get("retried") else ""))
    lines.append("")
    for a in summary["by_ratio"]:
        rate = "-" if a["success_rate"] is None else f"{a['success_rate']:.0%}"
        mt = "-" if a["mean_time_s"] is None else f"{a['mean_time_s']:.1f} s"
        lines.append(f"{a['ratio'] or '-':<9} {a['trials']} trials: success {rate}, "
                     f"mean touch {a['mean_touch'] if a['mean_touch'] is not None else '-'}, "
                     f"mean time {mt} ({a['overrides'] or 'profile'})")
    return "\n".join(lines)


class _Progress:
    """A one-line progress bar on stderr (one line per trial when not a terminal)."""

    def __init__(self, total: int, skipped: int) -> None:
        self.total, self.n, self.t0 = total, skipped, time.monotonic()
        self.ran = 0
        self.tty = sys.stderr.isatty()
        if skipped:
            print(f"study: {skipped}/{total} trials already recorded (resumed)",
                  file=sys.stderr)

    def step(self, spec: TrialSpec, outcome: dict[str, Any]) -> None:
        self.n += 1
        self.ran += 1
        el = time.monotonic() - self.t0
        left = self.total - self.n
        eta = el / self.ran * left
        width = 24
        fill = int(width * self.n / max(self.total, 1))
        what = "ERROR " + outcome["error"][:60] if "error" in outcome else (
            f"success={outcome.get('success')} time={outcome.get('total_time_s')}"
            + (" (retried: worker lost)" if outcome.get("retried") else ""))
        line = (f"[{'#' * fill}{'.' * (width - fill)}] {self.n}/{self.total} "
                f"{spec.label} seed {spec.seed}: {what} (eta {eta:.0f} s)")
        print(("\r" + line[:160].ljust(160)) if self.tty else line, file=sys.stderr,
              end="" if self.tty else "\n", flush=True)

    def done(self) -> None:
        if self.tty:
            print(file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m console.study``)."""
    parser = argparse.ArgumentParser(prog="teleop study")
    configure(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
