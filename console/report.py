"""``teleop report FILE… [--json] [--plot DIR]``: score recordings (DESIGN.md §12, §13).

For every recording: its state (complete, incomplete, damaged: each problem on a line),
the session (profile, seed), and every trial result it holds; across files the paper's
Table 6 scoreboard (ratio, trial, touch, boundary, time, best marked ``*``), per-phase
times, max force, time over ``F_threshold``, FORCE_STOPs, safety events and the loop's
stalls (plugin calls the machine held past the timeout: the engine's ``stall`` events), the
samples the engine rejected per source (INVALID_INPUT) and its episodes. A
damaged or truncated file is reported with what could be read (forces and safety events
come from the streams when no result was recorded). ``--plot DIR`` writes PNG figures per
file: EEF path vs the operator's hand path, the force profile with the ``F_threshold`` /
``F_max`` lines, and the histogram of per-tick EEF step sizes (the gesture paper's
Fig. 16), with matplotlib (the ``plot`` extra).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import sys
import tomllib
from pathlib import Path
from typing import Any

from console.errors import ConsoleError, RecordingError
from console.files import file_kind

DEFAULT_F_THRESHOLD_N = 40.0
DEFAULT_F_MAX_N = 70.0


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``teleop report`` arguments."""
    parser.add_argument("files", nargs="+", metavar="FILE", help="MCAP recordings")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="DIR",
                        help="write PNG figures per file into DIR (needs matplotlib)")


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or v is None:
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return None
    return None


def _vec3(v: Any) -> tuple[float, float, float] | None:
    """[x, y, z] from a list or a {"x","y","z"} dict; None when malformed."""
    if isinstance(v, dict):
        v = [v.get("x"), v.get("y"), v.get("z")]
    if isinstance(v, list) and len(v) >= 3:
        xs = [_num(x) for x in v[:3]]
        if all(x is not None and math.isfinite(x) for x in xs):
            return (xs[0], xs[1], xs[2])  # type: ignore[return-value]
    return None


def _eef_position(p: dict) -> tuple[float, float, float] | None:
    pose = p.get("pose")
    if isinstance(pose, dict):
        return _vec3(pose.get("position"))
    return _vec3(p.get("position"))


def _thresholds(session: dict[str, str]) -> tuple[float, float, str]:
    text = session.get("profile_text") or session.get("profile") or ""
    try:
        safety = tomllib.loads(text).get("safety", {}) if text else {}
        ft = float(safety.get("f_threshold_n", DEFAULT_F_THRESHOLD_N))
        fm = float(safety.get("f_max_n", DEFAULT_F_MAX_N))
        return ft, fm, "profile" if text else "defaults (no profile recorded)"
    except (tomllib.TOMLDecodeError, TypeError, ValueError, AttributeError):
        return DEFAULT_F_THRESHOLD_N, DEFAULT_F_MAX_N, "defaults (profile unreadable)"


def analyse(path: str | Path) -> dict[str, Any]:
    """Everything ``teleop report`` says about one file, JSON-ready (never raises on damage).

    Returns:
        ``file``, ``status`` (complete / incomplete / damaged / unreadable), ``damage``,
        ``session``, ``trials`` (recorded results), ``streams`` (figures recomputed from
        the recorded messages), and ``series`` (paths and forces, for plots; not in JSON).
    """
    from console.recording import open_reader

    out: dict[str, Any] = {"file": str(path)}
    try:
        rec = open_reader(path)
    except RecordingError as exc:
        return {**out, "status": "unreadable", "damage": [str(exc)], "session": {},
                "trials": [], "streams": {}, "series": {}}
    if not rec.is_mcap:
        status = "unreadable"
    elif rec.complete:
        status = "complete"
    elif not rec.closed:
        status = "incomplete"
    else:
        status = "damaged" if any("incomplete session" not in d for d in rec.damage) \
            else "incomplete"
    s = rec.session
    ft, fm, fsrc = _thresholds(s)
    session = {"profile": s.get("profile_name", ""), "seed": s.get("seed", ""),
               "profile_sha256": s.get("profile_sha256", ""),
               "console_version": s.get("console_version", ""),
               "f_threshold_n": ft, "f_max_n": fm, "thresholds_from": fsrc,
               "duration_s": round(rec.duration_s, 3), "messages": sum(rec.counts.values()),
               "dropped": rec.end.get("dropped", ""),
               "attachments": {name: hashlib.sha256(data).hexdigest()[:16]
                               for name, (_, data) in sorted(rec.attachments.items())}}
    trials, eef, eef_t, hand, force_t, force, eef_mode = [], [], [], [], [], [], []
    mode = "STANDBY"
    safety_events: dict[str, int] = {}
    stalls = 0  # plugin calls the machine held past plugin_timeout_s (engine "stall" events)
    rejected: dict[str, int] = {}  # samples the engine rejected per source (INVALID_INPUT)
    invalid_episodes = 0
    prev_active: set[str] = set()
    in_trial: float | None = None  # the stream's max |F| since the running trial began (N)
    t0 = rec.t_start_ns
    for m in rec.messages(["/trial/result", "/robot/eef", "/operator/truth", "/robot/wrench",
                           "/safety", "/mode", "/trial/events"]):
        p = m.payload
        if m.topic == "/trial/events":
            stalls += p.get("event") == "stall"
            if p.get("event") == "trial_start":
                in_trial = 0.0
            counts = p.get("rejected_samples")
            if isinstance(counts, dict):  # the session's totals so far (trial_stop, end)
                rejected = {str(k): int(v) for k, v in counts.items()
                            if isinstance(v, int) and not isinstance(v, bool)}
            elif p.get("event") == "invalid_input":
                invalid_episodes += 1
        elif m.topic == "/trial/result":
            row = _trial_row(p)
            row["stream_max_force_n"] = None if in_trial is None else round(in_trial, 6)
            trials.append(row)
            in_trial = None
        elif m.topic == "/robot/eef":
            pos = _eef_position(p)
            if pos is not None:
                eef.append(pos)
                eef_t.append((m.log_time_ns - t0) / 1e9)
                eef_mode.append(mode)
        elif m.topic == "/mode":
            new = p.get("to", p.get("mode"))
            if isinstance(new, str):
                mode = new
        elif m.topic == "/operator/truth":
            pos = _vec3(p.get("position"))
            if pos is not None:
                hand.append(pos)
        elif m.topic == "/robot/wrench":
            f = _vec3(p.get("force"))
            if f is not None:
                force_t.append((m.log_time_ns - t0) / 1e9)
                force.append(math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2))
                if in_trial is not None:
                    in_trial = max(in_trial, force[-1])
        elif m.topic == "/safety":
            active = p.get("active")
            if isinstance(active, list):
                now = {str(c) for c in active}
                for c in now - prev_active:
                    safety_events[c] = safety_events.get(c, 0) + 1
                prev_active = now
    dt = [b - a for a, b in zip(force_t, force_t[1:], strict=False)]
    period = sorted(dt)[len(dt) // 2] if dt else 0.0
    streams = {
        "max_force_n": round(max(force), 6) if force else None,
        "time_over_threshold_s": round(sum(period for f in force if f >= ft), 6),
        "safety_events": dict(sorted(safety_events.items())), "loop_stalls": stalls,
        "rejected_samples": dict(sorted(rejected.items())), "invalid_episodes": invalid_episodes,
        "eef_samples": len(eef), "hand_samples": len(hand),
    }
    return {**out, "status": status, "damage": list(rec.damage), "session": session,
            "trials": trials, "streams": streams,
            "series": {"eef": eef, "eef_t": eef_t, "eef_mode": eef_mode, "hand": hand,
                       "force_t": force_t, "force": force}}


def _trial_row(p: dict) -> dict[str, Any]:
    """A ``/trial/result`` payload (flat, or with a nested ``result``) as a table row."""
    r: dict = p["result"] if isinstance(p.get("result"), dict) else p
    phases: dict = r["phases"] if isinstance(r.get("phases"), dict) else {}
    return {
        "scale": str(p.get("scale", "")), "scale_notation": str(p.get("scale_notation", "")),
        "trial": p.get("trial"),
        "task": r.get("task", ""), "success": r.get("success"),
        "touch_violations": r.get("touch_violations"),
        "boundary_violation": r.get("boundary_violation"),
        "total_time_s": _num(r.get("total_time_s")),
        "max_force_n": _num(r.get("max_force_n")),
        "time_over_threshold_s": _num(r.get("time_over_threshold_s")),
        "force_stops": r.get("force_stops"),
        "phases": {str(k): _num(v) for k, v in phases.items()},
        "metrics": r.get("metrics") if isinstance(r.get("metrics"), dict) else {},
    }


def scoreboard(files: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Table 6 rows over every file's trials; ``best`` marks the best trial.

    Best: a successful trial with the fewest violations (touch + boundary), then the
    shortest total time.
    """
    rows = []
    for f in files:
        for t in f["trials"]:
            rows.append({"file": f["file"], **t, "best": False})

    def key(r: dict) -> tuple:
        touch = r["touch_violations"] if isinstance(r["touch_violations"], int) else 10**9
        return (touch + bool(r["boundary_violation"]), r["total_time_s"] or math.inf)

    ok = [r for r in rows if r["success"] is True and r["total_time_s"] is not None]
    if ok:
        min(ok, key=key)["best"] = True
    return rows


def _mmss(t: float | None) -> str:
    if t is None or not math.isfinite(t):
        return "-"
    m, s = divmod(t, 60)
    return f"{int(m):02d}:{s:04.1f}"


def result_fields(rows: list[dict], registry: Any = None) -> dict[str, tuple]:
    """task -> its ``Task.result_fields`` (metric key, heading), for the tasks in ``rows``
    that are installed here (others: their metrics under their own keys)."""
    from console.errors import PluginError
    from console.plugins import registry as load

    reg = registry or load()
    out: dict[str, tuple] = {}
    for task in {r["task"] for r in rows if r["task"]}:
        with contextlib.suppress(PluginError):
            out[task] = tuple(reg.get_task(task).result_fields)
    return out


def _metrics_text(metrics: dict, fields: tuple) -> str:
    """``heading value`` of each declared field, then the undeclared metrics by key."""
    named = [(h, metrics[k]) for k, h in fields if k in metrics]
    named += [(k, v) for k, v in metrics.items() if k not in {k for k, _ in fields}]
    return ", ".join(f"{h} {v:.4g}" if isinstance(v, float) else f"{h} {v}" for h, v in named)


def _text(files: list[dict], rows: list[dict], fields: dict[str, tuple] | None = None) -> str:
    out = []
    for f in files:
        s = f["session"]
        out.append(f"{f['file']}: {f['status']}")
        if s:
            sha = s["profile_sha256"][:12] or "?"
            out.append(f"  profile {s['profile'] or '?'} (sha256 {sha}), "
                       f"seed {s['seed'] or '?'}, {s['duration_s']:.1f} s, "
                       f"{s['messages']} messages")
            for name, digest in s["attachments"].items():
                out.append(f"  attachment {name} (sha256 {digest})")
        for d in f["damage"]:
            out.append(f"  ! {d}")
        st = f["streams"]
        if st:
            mf = st["max_force_n"]
            out.append(f"  streams (the whole recording, trials or not): max |F| "
                       f"{'-' if mf is None else f'{mf:.1f} N'}, "
                       f"over {s['f_threshold_n']:g} N for {st['time_over_threshold_s']:.3f} s, "
                       f"safety events {st['safety_events'] or 'none'}, "
                       f"loop stalls {st['loop_stalls']}")
            rej = st.get("rejected_samples")
            if rej and any(rej.values()):
                out.append("  rejected samples (INVALID_INPUT): " + ", ".join(
                    f"{role} {n}" for role, n in rej.items()) +
                    f" in {st['invalid_episodes']} episode{'s' * (st['invalid_episodes'] != 1)}")
        for t in f["trials"]:
            if ":" in t["scale"] and not t["scale_notation"]:
                out.append(f"  ! deprecated: {f['file']}: /trial/result field scale "
                           f"{t['scale']!r} (trial {t['trial']}) has no scale_notation; it was "
                           "recorded before ratios named their order and may list the pair "
                           "in another order (replay it to relabel)")
        if not f["trials"] and f["status"] != "unreadable":
            out.append("  no trial result recorded (the trial did not finish in this file)")
    if rows:
        out.append("")
        notations = {r["scale_notation"] for r in rows}
        head = f"ratio ({notations.pop()})" if len(notations) == 1 and "" not in notations \
            else "ratio"
        out.append(f"{head:<7} trial  touch  boundary  time      success  file")
        for r in rows:
            boundary = {True: "Out", False: "In"}.get(r["boundary_violation"], "-")
            touch = "-" if r["touch_violations"] is None else str(r["touch_violations"])
            succ = {True: "yes", False: "no"}.get(r["success"], "-")
            time_s = _mmss(r["total_time_s"]) + ("*" if r["best"] else " ")
            out.append(f"{r['scale'] or '-':<7} {r['trial'] if r['trial'] is not None else '-':<6} "
                       f"{touch:<6} {boundary:<9} {time_s:<9} {succ:<8} {Path(r['file']).name}")
        out.append("")
        for r in rows:
            phases = ", ".join(f"{k} {_mmss(v)}" for k, v in r["phases"].items()) or "-"
            mf, smf = r["max_force_n"], r.get("stream_max_force_n")
            stream = "" if smf is None else f" (the stream within the trial: {smf:.1f} N)"
            out.append(f"trial {r['trial']} ({Path(r['file']).name}): phases {phases}; "
                       f"max force {'-' if mf is None else f'{mf:.1f} N'}{stream}; over threshold "
                       f"{r['time_over_threshold_s'] or 0:.3f} s; FORCE_STOPs "
                       f"{r['force_stops'] if r['force_stops'] is not None else '-'}"
                       + (f"; {m}" if (m := _metrics_text(r["metrics"], (fields or {}).get(
                           r["task"], ()))) else ""))
    return "\n".join(out)


def plot(f: dict[str, Any], out_dir: Path) -> list[Path]:
    """Write the three figures of one analysed file; return their paths."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ConsoleError("--plot needs matplotlib: pip install 'teleop-console[plot]'") \
            from None
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = Path(f["file"]).stem
    ser = f["series"]
    written = []
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for ax, (name, pts) in zip(axes, (("EEF (base frame B)", ser["eef"]),
                                      ("operator hand (truth)", ser["hand"])), strict=True):
        if pts:
            xs, ys, zs = zip(*pts, strict=True)
            ax.plot(xs, ys, lw=1, label="x-y")
            ax.plot(xs, zs, lw=1, label="x-z", alpha=0.7)
            ax.legend()
        else:
            ax.text(0.5, 0.5, "not recorded", ha="center", transform=ax.transAxes)
        ax.set_title(name)
        ax.set_xlabel("x (m)")
        ax.set_aspect("equal", adjustable="datalim")
    fig.suptitle(f"{stem}: EEF path vs hand path")
    written.append(out_dir / f"{stem}_paths.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(ser["force_t"], ser["force"], lw=1, label="|F|")
    s = f["session"]
    ax.axhline(s.get("f_threshold_n", DEFAULT_F_THRESHOLD_N), color="orange", ls="--",
               label="F_threshold")
    ax.axhline(s.get("f_max_n", DEFAULT_F_MAX_N), color="red", ls="--", label="F_max")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("contact force (N)")
    ax.legend()
    ax.set_title(f"{stem}: force profile")
    written.append(out_dir / f"{stem}_force.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4))
    by_mode: dict[str, list[float]] = {}
    for a, b, md in zip(ser["eef"], ser["eef"][1:], ser["eef_mode"][1:], strict=False):
        step = 1e3 * math.dist(a, b)
        if step > 0:
            by_mode.setdefault(md, []).append(step)
    if by_mode:
        top = max(max(v) for v in by_mode.values())
        bins = [top * i / 50 for i in range(51)]
        for md, steps in sorted(by_mode.items()):
            ax.hist(steps, bins=bins, alpha=0.6, label=f"{md} ({len(steps)})")
        ax.set_yscale("log")
        ax.legend()
    ax.set_xlabel("EEF step per recorded tick (mm), by mode")
    ax.set_ylabel("count")
    ax.set_title(f"{stem}: step sizes")
    written.append(out_dir / f"{stem}_steps.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)
    return written


def run(args: argparse.Namespace) -> int:
    """Report on the files; exit 0 when every file could be read at least in part.

    Returns 1 when a file was unreadable (missing, not MCAP); damage alone is reported,
    not an error; 2 (one line, nothing read) when a path names no regular file (a FIFO,
    a directory, a device: reading one could wait for ever).
    """
    for p in args.files:
        with contextlib.suppress(OSError):  # (missing, a link loop: reported as unreadable)
            what = file_kind(os.stat(p).st_mode)
            if what:
                print(f"teleop report: {p}: not a regular file ({what})", file=sys.stderr)
                return 2
    files = [analyse(p) for p in args.files]
    rows = scoreboard(files)
    figures: list[str] = []
    if args.plot:
        for f in files:
            if f["status"] != "unreadable":
                figures += [str(p) for p in plot(f, Path(args.plot))]
    if args.json:
        public = [{k: v for k, v in f.items() if k != "series"} for f in files]
        print(json.dumps({"files": public, "scoreboard": rows, "figures": figures}))
    else:
        print(_text(files, rows, result_fields(rows, getattr(args, "registry", None))))
        for p in figures:
            print(f"wrote {p}")
    return 1 if any(f["status"] == "unreadable" for f in files) else 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m console.report``)."""
    parser = argparse.ArgumentParser(prog="teleop report")
    configure(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
