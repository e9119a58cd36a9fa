"""``teleop reproduce {imu-cwr,leap,all} [--quick] [--jobs N] --out DIR``.

Runs the papers' studies with the simulated operators, each trial a ``teleop run`` /
``teleop replay`` child process (the commands a user would type; ``--jobs`` at a time), and
writes ``DIR/REPORT.md`` (every figure: the paper's number, ours, a verdict) and PNGs.

- IMU-CWR Tables 4–5, the paper's own method: one operator circle is recorded once
  (``teleop run --task circle --record``), then every column is a ``teleop replay`` of
  that one recording with ``--set mapper.eps_l=… --set mapper.eps_a=…``. The ratios are
  the EEF path's over the operator's true hand path (``/operator/truth``) while the hand
  draws the circle (from the START into COARSE for ``circle_laps × circle_period_s``).
- IMU-CWR Table 6: pick-and-place at the paper's six ratios; "subjects" are seeds, each
  with 2 practice runs (not scored) and 4 trials.
- Leap Fig. 11: peg-in-hole phase times (grab, move, insert) over seeded sets.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from console import ConsoleError, open_reader
from teleop_papers import paper

STUDIES = ("imu-cwr", "leap", "all")
PAIRS = list(dict.fromkeys([*paper.TABLE_4, *paper.TABLE_5]))
SIZE_TOL = 0.20
"""A size ratio matches when within ±20 % of the paper's (the ``circle`` task's own
``size_tolerance``)."""
SHAPE_TOL = 0.10
"""A shape ratio matches when within ±0.10 of the paper's (Table 5's shapes span 1.11–1.30)."""
TIME_TOL = 0.25
"""A Table 6 mean time matches when within ±25 % of the paper's (its trial times vary ±25 %)."""

SLOW_HUMANS = ("the simulated operator has no reaction time, Fitts'-law movement time or "
               "visual search (the human operator model, issue 18 item 4, is not built yet)")
"""Why our times are shorter than the papers' novices'."""

FULL = {"laps": 2, "period_s": 0.002, "subjects": 3, "practice": 2, "trials": 4, "sets": 10}
QUICK = {"laps": 1, "period_s": 0.005, "subjects": 1, "practice": 0, "trials": 1, "sets": 1}
QUICK_CUTS = ("one circle lap at a 5 ms period (full: two at 2 ms), one Table 6 trial per "
              "ratio with no practice (full: 3 subjects × (2 practice + 4 trials)), one "
              "peg-in-hole set (full: ten, as the paper's).")
"""What ``--quick`` cuts: one lap at a 5 ms period for Tables 4–5 (full: two laps, 2 ms),
one subject with one trial and no practice per Table 6 ratio (full: 3 × (2 + 4)), one
peg-in-hole set (full: ten, as the paper's)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", choices=STUDIES, help="which paper's studies to run")
    parser.add_argument("--quick", action="store_true",
                        help="fewer laps, subjects and sets (see REPORT.md); ≤ 3 min on 2 cores")
    parser.add_argument("--jobs", type=int, default=2, help="trials run at once (default 2)")
    parser.add_argument("--out", required=True, help="folder for REPORT.md and the PNGs")


def run(args: argparse.Namespace) -> int:
    """Run the chosen studies; write ``REPORT.md`` and the figures. 0 when written."""
    if args.jobs < 1:
        print(f"teleop reproduce: --jobs {args.jobs}: must be at least 1", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"teleop reproduce: --out {out}: {exc.strerror}", file=sys.stderr)
        return 2
    budget, t0 = (QUICK if args.quick else FULL), time.monotonic()
    RERUNS.clear()
    imu, leap = args.study in ("imu-cwr", "all"), args.study in ("leap", "all")
    sections: list[str] = []
    summary: list[tuple[str, str, str, str]] = []
    try:
        from teleop_papers import figures

        with ThreadPoolExecutor(args.jobs) as pool:  # every study's trials queued at once
            record = pool.submit(record_circle, out, budget) if imu else None
            peg = fig_11(budget, pool) if leap else None
            t6 = table_6(budget, pool) if imu else None
            if record is not None and t6 is not None:
                rows, paths = tables_4_5(out, budget, pool, record.result())
                summary += verdict_tables_4_5(rows)
                sections.append(section_tables_4_5(rows, budget))
                figures.fig6(paths, out / "fig6_overlays.png")
                figures.tables_4_5(rows, out / "tables4_5.png")
                t6 = {p: [f.result() for f in fs] for p, fs in t6.items()}
                summary += verdict_table_6(t6)
                sections.append(section_table_6(t6, budget))
                figures.table_6(t6, out / "table6.png")
            if peg is not None:
                f11 = [f.result() for f in peg]
                summary += verdict_fig_11(f11)
                sections.append(section_fig_11(f11, budget))
                figures.fig_11(f11, out / "fig11_phases.png")
    except ConsoleError as exc:
        print(f"teleop reproduce: {exc}", file=sys.stderr)
        return 1
    load = os.getloadavg()[0]
    head = ["# Reproduction report", "",
            f"`teleop reproduce {args.study}{' --quick' if args.quick else ''} --jobs "
            f"{args.jobs}`: {time.monotonic() - t0:.0f} s wall, load {load:.1f} on "
            f"{os.cpu_count()} cores. Simulated operators (`imu-sim`, `leap-sim`), headless, "
            "seeded. Pairs are ε_l:ε_a, linear first, as the papers print them. "
            f"{'Quick: ' + QUICK_CUTS if args.quick else 'Full budget.'} "
            f"{len(RERUNS)} run(s) rerun once after a plugin timeout latched on the loaded "
            "host.", "",
            "| figure | paper | ours | verdict |", "|---|---|---|---|",
            *[f"| {a} | {b} | {c} | {d} |" for a, b, c, d in summary], ""]
    (out / "REPORT.md").write_text("\n".join(head + sections) + "\n", encoding="utf-8")
    print(f"wrote {out / 'REPORT.md'}")
    return 0


HANG_S = 2.0
"""``safety.plugin_timeout_s`` of every study run (s). The runs are headless and as fast as
they can (no wall clock in the loop), so a plugin call's wall time says nothing about the
scheme; at the default 0.25 s floor, 2–3 runs at once on 2 cores latched PLUGIN_FAULT in 2
of 3 ``all --quick`` runs (then on the backend's first ``scene()``, 261–356 ms, since made an
open-time call; a loaded host's other long calls remain)."""

RERUNS: list[str] = []
"""The trials of this run rerun once because a plugin timeout latched (a loaded host)."""


def teleop(*argv: str) -> dict:
    """One ``teleop`` child process with ``--json``; its report (the last JSON line).

    A run whose report latched a PLUGIN_FAULT (a plugin call over ``plugin_timeout_s`` on
    a loaded host) is run once more and named in
    ``RERUNS``; the second report stands.

    Raises:
        ConsoleError: the child printed no report (its last stderr line says why).
    """
    cmd = [sys.executable, "-m", "console.cli", *argv,
           "--set", f"safety.plugin_timeout_s={HANG_S}", "--json"]
    report = _child(cmd, argv)
    if "PLUGIN_FAULT" in latched(report):
        RERUNS.append(" ".join(argv))
        report = _child(cmd, argv)
    return report


def latched(report: dict) -> list[str]:
    """The latched faults of a ``teleop run`` or ``teleop replay`` report."""
    return list(report.get("latched") or (report.get("replay") or {}).get("latched") or [])


def _child(cmd: list[str], argv: tuple[str, ...]) -> dict:
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    for line in reversed(done.stdout.splitlines()):
        if line.startswith("{"):
            return dict(json.loads(line))
    why = (done.stderr.strip().splitlines() or ["no output"])[-1]
    raise ConsoleError(f"teleop {' '.join(argv[:3])}… exited {done.returncode}: {why}")


def clean(report: dict, what: str) -> dict:
    """``report``, or ConsoleError when its run latched (``what`` names the run)."""
    if latched(report):
        raise ConsoleError(f"{what}: latched {', '.join(latched(report))}; its path is not "
                           "the scheme's")
    return report


# --- Tables 4–5 -------------------------------------------------------------------------

def size_shape(points: np.ndarray) -> dict[str, float]:
    """Two readings of Fig. 6's size and shape of a (roughly planar) path (m).

    ``extent``: size = √(major · minor) of the principal extents (max − min along the two
    principal axes), shape = major / minor (the ``circle`` task's definition).
    ``rms``: size = 2 × the RMS distance from the centroid in the principal plane, shape =
    the ratio of the principal standard deviations (robust to a stray sample).
    """
    c = np.asarray(points, float) - np.mean(points, axis=0)
    _, sv, vt = np.linalg.svd(c, full_matrices=False)
    proj = c @ vt[:2].T
    ext = proj.max(axis=0) - proj.min(axis=0)
    major, minor = float(ext.max()), float(ext.min())
    sd = sv[:2] / math.sqrt(len(c))
    return {"extent_size": math.sqrt(major * minor), "extent_shape": major / minor,
            "rms_size": 2.0 * float(np.sqrt((proj ** 2).sum(axis=1).mean())),
            "rms_shape": float(sd[0] / sd[1])}


def drawing(file: Path, topic: str, seconds: float) -> np.ndarray:
    """Positions on ``topic`` (``/robot/eef`` or ``/operator/truth``) from the START into
    COARSE for ``seconds`` (the operator's circle), every 10 ms, (N, 3) m."""
    rec = open_reader(file)
    start = next((m.log_time_ns for m in rec.messages(["/mode"])
                  if m.payload.get("to") == "COARSE"), None)
    if start is None:
        raise ConsoleError(f"{file}: no START into COARSE recorded; the circle was not drawn")
    end, pts, last = start + int(seconds * 1e9), [], -1
    for m in rec.messages([topic]):
        if start <= m.log_time_ns <= end and m.log_time_ns - last >= 10_000_000:
            p = m.payload.get("pose", {}).get("position") if topic == "/robot/eef" \
                else m.payload.get("position")
            pts.append([p["x"], p["y"], p["z"]] if isinstance(p, dict) else p)
            last = m.log_time_ns
    if len(pts) < 10:
        raise ConsoleError(f"{file}: {topic}: {len(pts)} samples in the circle's window")
    return np.asarray(pts, float)


CIRCLE_PERIOD_S = 4.0
"""The operator's time per circle (s; ``imu-sim``'s ``circle_period_s``)."""


def record_circle(out: Path, budget: dict) -> Path:
    """The one operator circle, recorded (``DIR/data/circle.mcap``)."""
    data = out / "data"
    data.mkdir(exist_ok=True)
    original = data / "circle.mcap"
    laps = budget["laps"]
    clean(teleop("run", "--headless", "--profile", "demo-imu", "--task", "circle", "--seed", "0",
           "--record", str(original), "--overwrite",
           "--duration", f"{6.0 + CIRCLE_PERIOD_S * laps}",
           "--set", 'backend.plugin="kinematic"', "--set", 'input.arm.behaviour="circle"',
           "--set", f"input.arm.circle_laps={laps}",
           "--set", f"input.arm.circle_period_s={CIRCLE_PERIOD_S}",
           "--set", f"engine.period_s={budget['period_s']}", "--set", "input.arm.prelude_s=2.0"),
          f"{original} (the recorded circle)")
    return original


def tables_4_5(out: Path, budget: dict, pool: ThreadPoolExecutor, original: Path
               ) -> tuple[list[dict], dict]:
    """Replay the recorded circle at every Table 4–5 pair; rows of both definitions'
    EEF/hand ratios and the paths (hand, then per pair the EEF) for the figure."""
    seconds = CIRCLE_PERIOD_S * budget["laps"]
    hand = drawing(original, "/operator/truth", seconds)
    h = size_shape(hand)

    def replay(pair: tuple[int, int]) -> tuple[tuple[int, int], np.ndarray]:
        el, ea = pair
        file = out / "data" / f"circle-{el}-{ea}.mcap"
        clean(teleop("replay", str(original), "--set", f"mapper.eps_l={el}",
                     "--set", f"mapper.eps_a={ea}", "--record", str(file), "--overwrite"),
              f"{file} (the replay at {el}:{ea})")
        return pair, drawing(file, "/robot/eef", seconds)

    paths: dict = {"hand": hand}
    rows = []
    for pair, eef in pool.map(replay, PAIRS):
        e = size_shape(eef)
        paths[pair] = eef
        rows.append({"pair": pair, **{k: e[k] / h[k] for k in e}})
    return rows, paths


WHY = {
    ("Table 4", "size"): "ours is about proportional to the scale (one unit gain, set at "
    "5:5); the paper's loses most of the motion at low scales (0.05 at 1:1), which a linear "
    "map does not",
    ("Table 4", "shape"): "the paper's shapes vary 0.98–1.13 with no trend; ours stay near "
    "1 (an open-loop replay of one round circle)",
    ("Table 5", "size"): "ε_a moves ours little and the same way as ε_l (our circle's moment "
    "ω × q adds to the hand's motion), so our sizes span less than the paper's",
    ("Table 5", "shape"): "ours worsens whenever ε_l ≠ ε_a (the moment term distorts the "
    "circle), where the paper's falls steadily left to right",
}
"""The reason a Table 4–5 row differs (what the numbers show; tests/test_imu_paper.py)."""


def _ratio(p: tuple[int, int]) -> str:
    return f"{p[0]}:{p[1]}"


def _near(ours: float, theirs: float, tol: float, relative: bool) -> bool:
    return abs(ours - theirs) <= (tol * abs(theirs) if relative else tol)


def _rising(xs: list[float]) -> bool:
    return all(a < b for a, b in zip(xs, xs[1:], strict=False))


def verdict_tables_4_5(rows: list[dict]) -> list[tuple[str, str, str, str]]:
    """One summary row per claim of Tables 4–5 (principal-extent definition)."""
    by = {r["pair"]: r for r in rows}
    out = []
    for name, table in (("Table 4", paper.TABLE_4), ("Table 5", paper.TABLE_5)):
        for k, what, tol, rel in ((0, "size", SIZE_TOL, True), (1, "shape", SHAPE_TOL, False)):
            ours = {p: by[p][f"extent_{what}"] for p in table}
            theirs = {p: v[k] for p, v in table.items()}
            off = [p for p in table if not _near(ours[p], theirs[p], tol, rel)]
            band = f"±{tol:.0%}" if rel else f"±{tol:.2f}"
            cells = ", ".join(f"{_ratio(p)} {ours[p]:.2f} vs {theirs[p]:.2f}" for p in off[:3])
            verdict = f"matches ({band}, every cell)" if not off else (
                f"differs: {len(off)}/{len(table)} cells outside {band} ({cells}"
                f"{', …' if len(off) > 3 else ''}); {WHY[(name, what)]}")
            out.append((f"{name} {what} ratio",
                        f"{min(theirs.values()):.2f}–{max(theirs.values()):.2f}",
                        f"{min(ours.values()):.2f}–{max(ours.values()):.2f}", verdict))
    equal = [by[p]["extent_size"] for p in paper.TABLE_4]
    nearest = min(paper.TABLE_4, key=lambda p: abs(by[p]["extent_size"] - 1.0))
    trend = _rising(equal) and nearest == (5, 5)
    out.append(("Table 4: size rises with the scale, 5:5 nearest 1", "yes (5:5 0.99)",
                f"{'rising' if _rising(equal) else 'not rising'}, nearest {_ratio(nearest)}",
                "same trend" if trend else "differs: " + WHY[("Table 4", "size")]))
    for row in paper.TABLE_5_ROWS:
        left = [by[p]["extent_size"] for p in row[:3]]
        right = [by[p]["extent_size"] for p in row[2:]]
        text = f"left {'rising' if _rising(left) else 'not rising'}, right " \
               f"{'rising' if _rising(right) else 'not rising'}"
        verdict = "same trend" if _rising(left) and _rising(right) else (
            "differs: the right half (ε_a falling) — our circle's moment ω × q adds to the "
            "hand's motion where the paper's opposed it (tests/test_imu_paper.py, xfail)"
            if _rising(left) else "differs: the size does not rise with ε_l at fixed ε_a")
        out.append((f"Table 5 {_ratio(row[0])}…{_ratio(row[-1])}: size rises left to right",
                    "yes", text, verdict))
    return out


def claims(by: dict, definition: str) -> dict[str, bool]:
    """The papers' Table 4–5 conclusions, true or not of our rows under ``definition``
    (``extent`` or ``rms``)."""
    size = {p: r[f"{definition}_size"] for p, r in by.items()}
    shape = {p: r[f"{definition}_shape"] for p, r in by.items()}
    eq = list(paper.TABLE_4)
    out = {"Table 4: size rises with the scale": _rising([size[p] for p in eq]),
           "Table 4: 5:5 the size nearest 1": min(eq, key=lambda p: abs(size[p] - 1)) == (5, 5)}
    for row in paper.TABLE_5_ROWS:
        name = f"{_ratio(row[0])}…{_ratio(row[-1])}"
        out[f"Table 5 {name}: size rises left to right"] = _rising([size[p] for p in row])
        out[f"Table 5 {name}: shape falls left to right"] = _rising([-shape[p] for p in row])
    return out


def section_tables_4_5(rows: list[dict], budget: dict) -> str:
    by = {r["pair"]: r for r in rows}
    lines = ["## IMU-CWR Tables 4–5 (size and shape ratios)", "",
             f"One circle (`teleop run --task circle --record`, seed 0, {budget['laps']} lap(s) "
             f"of 4 s, `kinematic` backend at {budget['period_s'] * 1e3:g} ms), then one "
             "`teleop replay --set mapper.eps_l=… --set mapper.eps_a=…` of it per pair. Ratio "
             "= EEF path / the operator's true hand path over the drawing (the hand eases in and "
             "out over a quarter lap each end, so one lap is about 7/8 of a turn). Fig. 6's "
             "definitions "
             "are not in the text; two readings: **extent** — size √(major·minor) of the "
             "principal extents, shape major/minor (verdicts use this one); **rms** — size "
             "2 × RMS radius in the principal plane, shape the ratio of principal SDs.", ""]
    for title, table in (("Table 4 (equal scales)", paper.TABLE_4),
                         ("Table 5 (pairs)", paper.TABLE_5)):
        lines += [f"**{title}**", "",
                  "| ε_l:ε_a | paper size | extent size | rms size | paper shape | "
                  "extent shape | rms shape |", "|---|---|---|---|---|---|---|"]
        for p, (size, shape) in table.items():
            r = by[p]
            lines.append(f"| {_ratio(p)} | {size:.2f} | {r['extent_size']:.2f} | "
                         f"{r['rms_size']:.2f} | {shape:.2f} | {r['extent_shape']:.2f} | "
                         f"{r['rms_shape']:.2f} |")
        lines.append("")
    lines += ["How the conclusions change with the definition (paper: yes to each):", "",
              "| claim | extent | rms |", "|---|---|---|"]
    ext, rms = claims(by, "extent"), claims(by, "rms")
    lines += [f"| {c} | {'yes' if ext[c] else 'no'} | {'yes' if rms[c] else 'no'} |"
              for c in ext]
    lines += [
              "", "![Fig. 6](fig6_overlays.png) ![Tables 4–5](tables4_5.png)", ""]
    return "\n".join(lines)


# --- Table 6 ----------------------------------------------------------------------------

def table_6(budget: dict, pool: ThreadPoolExecutor) -> dict:
    """Pick-and-place at the six ratios, queued: per ratio the scored trials' futures."""
    runs = budget["practice"] + budget["trials"]
    jobs = [(pair, subj, k) for pair in paper.TABLE_6 for subj in range(budget["subjects"])
            for k in range(runs)]

    def one(job):
        (el, ea), subj, k = job
        return teleop("run", "--headless", "--profile", "demo-imu", "--seed",
                      str(1000 * subj + k), "--set", f"mapper.eps_l={el}",
                      "--set", f"mapper.eps_a={ea}")

    out: dict = {pair: [] for pair in paper.TABLE_6}
    for job in jobs:
        if job[2] >= budget["practice"]:  # practice runs are run, not scored
            out[job[0]].append(pool.submit(one, job))
        else:
            pool.submit(one, job)
    return out


def _t6(reports: list[dict]) -> tuple[float, float, float]:
    """(mean total time of the trials that ended (s), touch share, out share)."""
    times = [r["total_time_s"] for r in reports if r.get("total_time_s")]
    n = len(reports)
    return (float(np.mean(times)) if times else float("nan"),
            sum(r["touch_violations"] > 0 for r in reports) / n,
            sum(bool(r["boundary_violation"]) for r in reports) / n)


def verdict_table_6(t6: dict) -> list[tuple[str, str, str, str]]:
    out = []
    ours = {p: _t6(rs) for p, rs in t6.items()}
    for p, (times, touch, outs) in paper.TABLE_6.items():
        t, tv, ov = ours[p]
        pt = float(np.mean(times))
        ok = _near(t, pt, TIME_TOL, True)
        out.append((f"Table 6 {_ratio(p)} time, touch, out", f"{pt:.0f} s, {touch}/4, {outs}/4",
                    f"{t:.0f} s, {tv:.0%}, {ov:.0%}",
                    f"time matches (±{TIME_TOL:.0%})" if ok else
                    f"time differs (±{TIME_TOL:.0%}): ours {pt / t:.0f}× faster — {SLOW_HUMANS}"))
    touched = sum(r["touch_violations"] > 0 for rs in t6.values() for r in rs)
    n = sum(len(rs) for rs in t6.values())
    paper_touch = sum(v[1] for v in paper.TABLE_6.values())
    share = touched / n
    out.append(("Table 6 touch violations, all ratios", f"{paper_touch}/24 trials",
                f"{touched}/{n} trials",
                "matches (share within ±0.15)" if abs(share - paper_touch / 24) <= 0.15 else
                "differs: our operator touches the start and goal areas' edges far less "
                "often than the paper's novices; the cause is not established"))
    fast = np.nanmean([ours[p][0] for p in paper.TABLE_6 if p[0] == 6]) < \
        np.nanmean([ours[p][0] for p in paper.TABLE_6 if p[0] == 5])
    out.append(("Table 6: time falls as ε_l rises", "6:x faster than 5:x",
                "6:x faster" if fast else "6:x not faster",
                "same trend" if fast else "differs"))
    viol = {p: ours[p][1] + ours[p][2] for p in ours}
    worst = max(viol, key=lambda p: viol[p])
    out.append(("Table 6: 6:6 the most violations", "6:6 (4/4 touch, 2/4 out)",
                f"{_ratio(worst)} ({viol[worst]:.2f} per trial)",
                "same trend" if worst == (6, 6) else "differs"))
    return out


def section_table_6(t6: dict, budget: dict) -> str:
    lines = ["## IMU-CWR Table 6 (pick-and-place)", "",
             f"`teleop run --profile demo-imu` at each ratio; {budget['subjects']} subject(s) "
             f"(seeds) × ({budget['practice']} practice, not scored, + {budget['trials']} "
             "trials); each trial is its own process, so nothing is learnt between trials. "
             "Time is the task's total time of the trials that ended.", "",
             "| ratio | paper mean time | ours | paper touch | ours | paper out | ours |",
             "|---|---|---|---|---|---|---|"]
    for p, (times, touch, outs) in paper.TABLE_6.items():
        t, tv, ov = _t6(t6[p])
        lines.append(f"| {_ratio(p)} | {np.mean(times):.0f} s | {t:.0f} s | {touch}/4 | "
                     f"{tv:.0%} | {outs}/4 | {ov:.0%} |")
    return "\n".join([*lines, "", "![Table 6](table6.png)", ""])


# --- Leap Fig. 11 -----------------------------------------------------------------------

def fig_11(budget: dict, pool: ThreadPoolExecutor) -> list:
    """Peg-in-hole sets on ``demo-leap``, queued: the reports' futures."""
    return [pool.submit(teleop, "run", "--headless", "--profile", "demo-leap", "--task",
                        "peg-in-hole", "--seed", str(s + 1)) for s in range(budget["sets"])]


def _phases(reports: list[dict]) -> dict[str, tuple[float, float]]:
    ok = [r for r in reports if r.get("success") is True] or reports
    return {k: (float(np.mean([r["phases"].get(k, math.nan) for r in ok])),
                float(np.std([r["phases"].get(k, math.nan) for r in ok])))
            for k in paper.FIG_11}


def verdict_fig_11(reports: list[dict]) -> list[tuple[str, str, str, str]]:
    ours = _phases(reports)
    out = []
    for k, (m, sd) in paper.FIG_11.items():
        om, osd = ours[k]
        ok = abs(om - m) <= sd
        text = "not reached" if math.isnan(om) else f"{om:.1f} ± {osd:.1f} s"
        out.append((f"Fig. 11 {k} phase", f"{m:.1f} ± {sd:.1f} s", text,
                    "matches (within the paper's ± 1 SD)" if ok else
                    f"differs: {SLOW_HUMANS}" if not math.isnan(om) else
                    "differs: no peg inserted within the trial's time limit (the compliant "
                    "hole search did not find the hole)"))
    longest = max(ours, key=lambda k: -1.0 if math.isnan(ours[k][0]) else ours[k][0])
    inserted = sum(r.get("success") is True for r in reports)
    why = ("differs: our operator finds and grips the peg at once (no visual search); the "
           "hole search is what takes time") if inserted else (
           f"differs: no peg inserted in {len(reports)} set(s) within the trial's time limit")
    out.append(("Fig. 11 longest phase", "grab", longest,
                "same trend" if longest == "grab" else why))
    return out


def section_fig_11(reports: list[dict], budget: dict) -> str:
    ok = sum(r.get("success") is True for r in reports)
    lines = ["## Leap Fig. 11 (peg-in-hole phase times)", "",
             f"`teleop run --profile demo-leap --task peg-in-hole`, {budget['sets']} seeded "
             f"set(s), {ok} inserted; phases as the task reports them (means over the "
             "inserted sets, or over all when none was; a phase never reached is blank).", "",
             "| phase | paper | ours |", "|---|---|---|"]
    for k, (om, osd) in _phases(reports).items():
        m, sd = paper.FIG_11[k]
        ours = "" if math.isnan(om) else f"{om:.1f} ± {osd:.1f} s"
        lines.append(f"| {k} | {m:.1f} ± {sd:.1f} s | {ours} |")
    return "\n".join([*lines, "", "![Fig. 11](fig11_phases.png)", ""])


def main(argv: list[str] | None = None) -> int:
    """``python -m teleop_papers.reproduce`` (as ``teleop reproduce``)."""
    parser = argparse.ArgumentParser(prog="teleop reproduce")
    configure(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
