"""Replay: a recording's raw inputs through a (possibly different) profile (DESIGN.md §13).

``ReplaySource`` (input source ``replay``) hands back the samples recorded for one role
at the engine tick at which they were first received, so with the recorded profile and
seed the deterministic engine reproduces the recorded trial exactly; with another scale
(``--set mapper.eps_l=…``) or profile the same hand motion drives the robot open-loop,
as the CWR paper built its scale tables.

``teleop replay FILE [--profile P] [--set KEY=VALUE]… [--record OUT] [--json]`` runs one
headless trial that way, records it (beside the original by default) and prints the
original and the new result side by side. A console session (one with operator commands)
is replayed whole: at its recorded tick times, with the operator's commands applied after
the ticks they followed, so each of its trials is compared with its original.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from console.errors import ConsoleError, PluginError, RecordingError
from console.files import file_kind
from console.interfaces import InputSource, Option
from console.plausibility import SampleBounds
from console.types import Sample, SourceHealth

if TYPE_CHECKING:
    from console.engine import OperatorCommand
    from console.plugins import Registry
    from console.recording import Recording

COMPARED = ("success", "touch_violations", "boundary_violation", "total_time_s",
            "max_force_n", "time_over_threshold_s", "force_stops", "phases", "metrics")
"""Every field of a trial's result (``TrialResult.to_dict`` but the task's name): a replay
with the recorded profile must reproduce each exactly, and its verdict reads
``identical`` only when all are equal."""
PRINT_DIGITS = 3
"""Decimals a printed value keeps (the recording's times are ms ticks, forces 0.001 N)."""


class ReplaySource(InputSource):
    """Feeds back one role's recorded samples at their recorded engine tick times.

    A sample recorded as received at tick time ``t`` is returned by the first ``read``
    with ``now_ns ≥ t``; when several fall into one read (a coarser period), the newest
    is returned carrying the mode events of all of them, so no event is lost. The
    recording is loaded in ``open``; a missing or unreadable file leaves the source
    disconnected (``health`` says why), it never raises. Once open, ``bounds`` (on the
    instance) are those of the plugin that recorded the role, so its samples are judged
    as they were live.
    """

    name = "replay"
    description = "replays one role's recorded input samples from an MCAP recording"
    options = (
        Option("file", "str", "", "the MCAP recording to replay (path)"),
        Option("role", "str", "", "the recorded role to replay (default: this role)"),
        Option("plugins_dir", "str", "", "the plugin folder to find the recorded source's "
               "plugin in, for its bounds (default: installed plugins only)"),
    )

    @classmethod
    def validate(cls, options: Any) -> list[str]:
        """``file`` names an existing regular file (``open`` reads it)."""
        path = options["file"]
        if not path:
            return ["file: no recording given (file = \"PATH.mcap\")"]
        try:
            what = file_kind(os.stat(Path(path).expanduser()).st_mode)
        except FileNotFoundError:
            what = "no such file"
        except OSError as exc:
            what = f"cannot read ({exc.strerror or exc})"
        return [f"file: {path!r}: {what}, not a recording"] if what else []

    def __init__(self, options: Any = None, context: Any = None) -> None:
        super().__init__(options, context)
        self._samples: list[tuple[int, Sample]] = []
        self._i = 0
        self._loaded = False
        self._error = ""
        self._last: Sample | None = None
        self._rate = 0.0

    @property
    def recorded_role(self) -> str:
        """The role whose samples are replayed."""
        return self.opts["role"] or self.context.role

    def open(self) -> None:
        """Load the recording (once); problems go to ``health().error``."""
        if self._loaded or self._error:
            return
        path = self.opts["file"]
        if not path:
            self._error = "no recording given (option file)"
            return
        from console.plugins import registry
        from console.recording import open_reader

        try:
            rec = open_reader(Path(path).expanduser())  # as ``validate`` found it
        except RecordingError as exc:
            self._error = str(exc)
            return
        role = self.recorded_role
        self._samples = rec.samples(role)
        if not self._samples:
            roles = sorted({s.source for _, s in rec.samples()})
            self._error = (f"{path}: no samples recorded for role {role!r}; "
                           f"recorded roles: {', '.join(roles) or 'none'}")
            return
        if role != self.context.role:
            self._samples = [(t, replace(s, source=self.context.role))
                             for t, s in self._samples]
        span = (self._samples[-1][0] - self._samples[0][0]) / 1e9
        self._rate = (len(self._samples) - 1) / span if span > 0 else 0.0
        # per replayed file: the recorded source's own bounds shadow the class's None
        self.bounds = _recorded_bounds(  # type: ignore[misc]
            rec.session, role, registry(self.opts["plugins_dir"] or None))
        self._loaded = True

    def close(self) -> None:
        """Nothing to release."""

    def read(self, now_ns: int) -> Sample | None:
        """The newest recorded sample due by ``now_ns`` (events of skipped ones merged)."""
        if not self._loaded:
            return None
        n = len(self._samples)
        j = self._i
        while j < n and self._samples[j][0] <= now_ns:
            j += 1
        if j == self._i:
            return None
        due = self._samples[self._i:j]
        self._i = j
        sample = due[-1][1]
        if len(due) > 1:
            events = tuple(e for _, s in due for e in s.events)
            if events != sample.events:
                sample = replace(sample, events=events)
        self._last = sample
        return sample

    def health(self, now_ns: int) -> SourceHealth:
        """Connected once loaded; age of the last sample handed back."""
        age = (now_ns - self._last.t_ns) / 1e9 if self._last is not None else float("inf")
        return SourceHealth(name=self.context.role, rate_hz=self._rate, age_s=age,
                            connected=self._loaded, error=self._error)

    @property
    def finished(self) -> bool:
        """Every recorded sample has been handed back."""
        return self._loaded and self._i >= len(self._samples)


def _recorded_bounds(session: dict, role: str, plugins: Registry) -> SampleBounds | None:
    """The declared bounds of the input plugin that recorded ``role``, found in
    ``plugins`` (None when the recording does not say which, or it is not there)."""
    inputs = _json_dict(session.get("effective_profile")).get("input")
    spec = inputs.get(role) if isinstance(inputs, dict) else None
    plugin = spec.get("plugin") if isinstance(spec, dict) else None
    if not isinstance(plugin, str):
        return None
    try:
        cls = plugins.get("input", plugin)
        return cls.bounds if issubclass(cls, InputSource) else None
    except PluginError:
        return None


# ---------------------------------------------------------------------------------------
# teleop replay
# ---------------------------------------------------------------------------------------


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``teleop replay`` arguments."""
    parser.add_argument("file", metavar="FILE", help="the MCAP recording to replay")
    parser.add_argument("--profile", help="replay through this profile instead of the "
                        "recorded one (its inputs are replaced by the recording's)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a profile value, e.g. mapper.eps_l=4 (repeatable)")
    parser.add_argument("--record", metavar="OUT",
                        help="record the replay here (default beside FILE: FILE.replay.mcap, "
                        "or FILE.replay-<profile>-<key=value…>.mcap)")
    parser.add_argument("--keep-commands", action="store_true",
                        help="re-apply the operator's recorded scale key presses even for a "
                        "scale --set overrides (default: the --set value holds, the presses "
                        "are listed as skipped)")
    parser.add_argument("--overwrite", action="store_true",
                        help="let the replay's recording replace an existing file")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def replay_plan(file: str | Path, *, profile: str | None = None,
                overrides: list[str] | None = None, registry: Any = None) -> dict[str, Any]:
    """What a replay of ``file`` will run: the profile, seed, duration and the original;
    ``registry``: the plugins to run it with (default: entry points only).

    Raises:
        ConsoleError: the recording lacks what a replay needs (profile, samples), or the
            profile's input roles cannot be matched to the recorded ones.
    """
    from console.profiles import PluginSpec, load_profile, parse_profile
    from console.recording import open_reader

    rec = open_reader(file)  # one clear line for a missing file, a symlink loop, a FIFO
    path = Path(file).resolve()
    if not rec.is_mcap:
        raise RecordingError(f"{file}: not an MCAP recording")
    s = rec.session
    text = s.get("profile_text") or s.get("profile")
    recorded_overrides = _json_list(s.get("overrides"))
    effective = _json_dict(s.get("effective_profile"))
    if effective:  # the profile as it ran (with --set / --task applied): exact
        text, recorded_overrides = _toml(effective), []
    if profile is None:
        if not text:
            raise RecordingError(f"{file}: the recording holds no profile text "
                                 "(damaged session metadata?); give --profile")
        prof = parse_profile(text, name=s.get("profile_name") or "recorded",
                             overrides=[*recorded_overrides, *(overrides or [])],
                             registry=registry)
    else:
        prof = load_profile(profile, overrides=list(overrides or []), registry=registry)
    results = rec.results()
    original = results[-1] if results else None
    task = s.get("task") or (original or {}).get("task")
    if task and task != prof.task.plugin and profile is None:
        prof = prof.with_task(task, registry)
    commands = recorded_commands(rec)
    recorded_roles = sorted({smp.source for _, smp in rec.samples()}
                            - ({"keyboard"} if commands else set()))
    if not recorded_roles:
        raise RecordingError(f"{file}: no input samples recorded; nothing to replay")
    roles = list(prof.inputs)
    if set(roles) == set(recorded_roles):
        mapping = {r: r for r in roles}
    elif len(roles) == 1 and len(recorded_roles) == 1:
        mapping = {roles[0]: recorded_roles[0]}
    else:
        raise ConsoleError(
            f"cannot match the profile's input roles ({', '.join(roles)}) to the recorded "
            f"ones ({', '.join(recorded_roles)}); use a profile with the recorded roles")
    folder = getattr(registry, "plugins_dir", None) or prof.plugins_dir or ""
    prof = replace(prof, inputs={
        role: PluginSpec("replay", {"file": str(path), "role": rec_role,
                                    "plugins_dir": str(folder)})
        for role, rec_role in mapping.items()})
    try:
        seed = int(s.get("seed", "0"))
    except ValueError:
        seed = 0
    stop_ns = None
    for m in rec.messages(["/trial/events"]):
        if m.payload.get("event") == "trial_stop":
            stop_ns = m.log_time_ns
    period = float(prof.engine["period_s"])
    recorded_ticks = rec.log_times("/command/raw")
    # the first tick's time: 0 for a simulated run; a real-time run's ticks are on the
    # monotonic clock, and a replay ticking from 0 would first spin through that many
    # seconds of ticks before any recorded sample fell due
    origin = recorded_ticks[0] if recorded_ticks else 0
    duration = None
    if s.get("duration_s"):
        duration = float(s["duration_s"])
    elif stop_ns is not None:
        duration = (stop_ns - origin) / 1e9 + period  # the trial's last tick, inclusive
    ticks = recorded_ticks if commands else []
    if commands and not ticks:
        raise RecordingError(f"{file}: operator commands but no engine ticks recorded "
                             "(/command/raw); nothing to replay them against")
    return {"profile": prof, "seed": seed, "duration_s": duration, "origin_ns": origin,
            "original": original,
            "originals": results, "recording": rec, "roles": mapping,
            "commands": commands, "ticks": ticks,
            "recorded": {name: data for name, (_, data) in rec.attachments.items()}}


def recorded_commands(rec: Recording) -> dict[int, list[OperatorCommand]]:
    """The operator's commands of a console session, by the log time (ns) of the tick
    after which the engine applied them (``/trial/events`` ``operator``); {} for a
    headless run. A ``trial`` command (a toggle) carries what it did then as its value:
    ``"start"`` or ``"stop"`` (the ``trial_start`` / ``trial_stop`` event it caused).

    Raises:
        RecordingError: a command's value cannot be read back.
    """
    import ast

    from console.engine import OperatorCommand

    out: dict[int, list[OperatorCommand]] = {}
    toggle: tuple[int, int] | None = None  # (log time, index) of the last trial command
    for m in rec.messages(["/trial/events"]):
        event, t_ns = m.payload.get("event"), m.log_time_ns
        if event in ("trial_start", "trial_stop") and toggle and toggle[0] == t_ns:
            cmd = out[t_ns][toggle[1]]
            out[t_ns][toggle[1]] = replace(cmd, value=event.removeprefix("trial_"))
            toggle = None
        if event != "operator":
            continue
        kind, text = m.payload.get("command"), m.payload.get("value", "None")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError) as exc:
            raise RecordingError(f"{rec.path}: operator command {kind!r} at "
                                 f"{t_ns / 1e9:.3f} s has an unreadable value "
                                 f"{text!r}") from exc
        at = out.setdefault(t_ns, [])
        at.append(OperatorCommand(str(kind), value))
        toggle = (t_ns, len(at) - 1) if kind == "trial" else toggle
    return out


def _as_intended(cmds: list[OperatorCommand], running: bool) -> list[OperatorCommand]:
    """The ``trial`` toggles that do now what they did in the recording: a trial still
    running where the operator started the next (another scale, say) is stopped first; a
    stop finds nothing to stop when the task already ended it."""
    out = []
    for cmd in cmds:
        if cmd.kind != "trial" or cmd.value not in ("start", "stop"):
            out.append(cmd)
            continue
        toggle = replace(cmd, value=None)
        if cmd.value == "start":
            out.extend([toggle, toggle] if running else [toggle])
            running = True
        elif running:
            out.append(toggle)
            running = False
    return out


def replay_session(plan: dict[str, Any], record: str | Path | None,
                   overwrite: bool = False, progress: Any = None) -> list[dict[str, Any]]:
    """Replay a console session: tick at the recorded tick times (the governor limits
    acceleration over the recorded time between them) and apply the operator's
    commands after the ticks they followed, as the console's engine did (trials started,
    stopped and ended by their task, scales set, e-stops), headless; trials start and stop
    where the operator started and stopped them (``_as_intended``); ``overwrite``: the
    recording may replace an existing file; ``progress(done)`` (0..1) is called every 1 %
    of the ticks. Returns each trial's result dict in order."""
    from console.engine import Session

    session = Session(plan["profile"], seed=plan["seed"], record=record,
                      recorded=plan["recorded"], overwrite=overwrite)
    commands = dict(plan["commands"])  # each applied once, after the first tick at its time
    try:
        session.open()
        previous = 0  # the previous tick's time (ns): the governor's dt, as the loop gave it
        ticks = plan["ticks"]
        step = max(1, len(ticks) // 100)
        for k, t_ns in enumerate(ticks):
            if progress is not None and k % step == 0:
                progress(k / len(ticks))
            session.tick(t_ns, (t_ns - previous) * 1e-9 if previous else None)
            previous = t_ns
            session.between_ticks(_as_intended(commands.pop(t_ns, []), session.trial_running))
    finally:
        session.close()
    return [{"trial": i + 1, "scale": scale, **r.to_dict()}
            for i, (scale, r) in enumerate(session.results)]


def _json_dict(v: str | None) -> dict:
    try:
        out = json.loads(v) if v else {}
    except ValueError:
        return {}
    return out if isinstance(out, dict) else {}


def _toml(data: dict, prefix: str = "") -> str:
    """TOML text of nested dicts of scalars and lists (an effective profile)."""
    scalars = {k: v for k, v in data.items() if not isinstance(v, dict) and v is not None}
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    lines = [f"[{prefix}]"] if prefix and (scalars or not tables) else []
    lines += [f"{json.dumps(str(k))} = {json.dumps(v)}" for k, v in scalars.items()]
    for k, v in tables.items():
        key = json.dumps(str(k))
        lines.append(_toml(v, f"{prefix}.{key}" if prefix else key))
    return "\n".join(lines)


def _json_list(v: str | None) -> list[str]:
    if not v:
        return []
    try:
        out = json.loads(v)
    except ValueError:
        return []
    return [str(x) for x in out] if isinstance(out, list) else []


def default_output(file: str | Path, profile: str | None, sets: list[str]) -> Path:
    """``FILE.replay.mcap``, or ``FILE.replay-<profile>-<key=value…>.mcap`` beside it."""
    import re

    parts = ([Path(profile).stem] if profile else []) + [
        f"{k.rsplit('.', 1)[-1]}={v}" for k, _, v in (x.partition("=") for x in sets)]
    tag = re.sub(r"[^A-Za-z0-9.=_-]+", "-", "_".join(parts))
    return Path(file).with_suffix(f".replay-{tag}.mcap" if tag else ".replay.mcap")


def skip_overridden(commands: dict[int, list[OperatorCommand]], sets: list[str]
                    ) -> tuple[dict[int, list[OperatorCommand]], list[str]]:
    """The recorded commands without the scale key presses (``set_scale``) of a scale that
    a ``--set mapper.<option>`` overrides (the option is the scale, or a per-mode preset of
    it: ``s_coarse`` of ``s``, ``fine_eps_l`` of ``eps_l``), and a line per skipped one."""
    options = [k.split("=", 1)[0].strip().removeprefix("mapper.") for k in sets
               if k.strip().startswith("mapper.")]

    def overridden(name: str) -> bool:
        return any(o == name or o.startswith(f"{name}_") or o.endswith(f"_{name}")
                   for o in options)

    kept: dict[int, list[OperatorCommand]] = {}
    skipped = []
    for t_ns, cmds in commands.items():
        for cmd in cmds:
            if cmd.kind == "set_scale" and isinstance(cmd.value, tuple | list) and \
                    cmd.value and overridden(str(cmd.value[0])):
                skipped.append(f"{t_ns / 1e9:.3f} s: {cmd.value[0]} = {cmd.value[1]!r}")
            else:
                kept.setdefault(t_ns, []).append(cmd)
    return kept, skipped


class ProgressBar:
    """``replaying ━━━━━━━━──── 45 %`` on a terminal, drawn once a replay has taken
    ``AFTER_S`` (a short one shows nothing), cleared at the end."""

    AFTER_S = 2.0
    CELLS = 30

    def __init__(self, stream: Any) -> None:
        import time

        self.stream = stream
        self.t0 = time.monotonic()
        self.shown = False

    def __call__(self, done: float) -> None:
        import time

        if time.monotonic() - self.t0 < self.AFTER_S:
            return
        full = round(self.CELLS * done)
        self.stream.write(f"\rreplaying {'━' * full}{'─' * (self.CELLS - full)} "
                          f"{100 * done:3.0f} %")
        self.stream.flush()
        self.shown = True

    def done(self) -> None:
        """Clear the bar's line."""
        if self.shown:
            self.stream.write("\r" + " " * (self.CELLS + 16) + "\r")
            self.stream.flush()


def _shown(value: Any) -> str:
    """A result value as printed: floats (also in phases / metrics) to ``PRINT_DIGITS``."""
    if isinstance(value, float):
        return f"{round(value, PRINT_DIGITS):g}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_shown(v)}" for k, v in value.items()) + "}"
    return str(value)


def compare(original: dict | None, new: dict) -> dict[str, Any]:
    """Field-by-field comparison of the ``COMPARED`` result fields."""
    if original is None:
        return {"same": False, "differences": {"original": "no result recorded"}}
    diff = {k: {"original": original.get(k), "replay": new.get(k)} for k in COMPARED
            if original.get(k) != new.get(k)}
    return {"same": not diff, "differences": diff}


def run(args: argparse.Namespace) -> int:
    """Replay one recording; print both results. Exit 0 (a difference is a finding)."""
    from console.engine import run_headless

    plan = replay_plan(args.file, profile=args.profile, overrides=args.set,
                       registry=getattr(args, "registry", None))
    out = Path(args.record) if args.record else default_output(args.file, args.profile,
                                                                args.set)
    if os.path.realpath(out) == os.path.realpath(args.file):  # (a link loop: no error)
        raise ConsoleError("--record must not overwrite the recording being replayed")
    overwrite = bool(getattr(args, "overwrite", False))
    damage = list(plan["recording"].damage)
    for line in damage:  # what the replay lacks (a lost chunk: its inputs), said up front
        print(f"warning: {args.file}: {line}", file=sys.stderr)
    skipped: list[str] = []
    if plan["commands"] and args.set and not getattr(args, "keep_commands", False):
        plan["commands"], skipped = skip_overridden(plan["commands"], list(args.set))
    if plan["commands"]:  # a console session: its ticks and operator commands
        bar = ProgressBar(sys.stderr) if sys.stderr.isatty() and not args.json else None
        replays = replay_session(plan, out, overwrite=overwrite, progress=bar)
        if bar is not None:
            bar.done()
        originals = plan["originals"]
    else:
        replays = [run_headless(plan["profile"], seed=plan["seed"],
                                duration_s=plan["duration_s"], record=out,
                                recorded=plan["recorded"], overwrite=overwrite,
                                origin_ns=plan["origin_ns"])]
        originals = [plan["original"]]
    trials = []
    for i in range(max(len(originals), len(replays))):
        orig = originals[i] if i < len(originals) else None
        new = replays[i] if i < len(replays) else {}
        trials.append({"trial": i + 1, "original": orig, "replay": new,
                       **compare(orig, new)})
    last = trials[-1] if trials else {"original": None, "replay": {}, "same": False,
                                      "differences": {"original": "no trial recorded"}}
    payload = {"file": str(args.file), "profile": plan["profile"].name,
               "overrides": list(args.set), "seed": plan["seed"], "roles": plan["roles"],
               "console_session": bool(plan["commands"]), "trials": trials,
               "original": last["original"], "replay": last["replay"],
               "recording": str(out), "damage": damage, "skipped_commands": skipped,
               "same": all(t["same"] for t in trials) and bool(trials),
               "differences": last["differences"]}
    if args.json:
        print(json.dumps(payload))
        return 0
    how = (f"{len(plan['ticks'])} recorded ticks and "
           f"{sum(map(len, plan['commands'].values()))} operator commands"
           if plan["commands"] else "one headless trial")
    print(f"replay of {args.file} through {plan['profile'].name}"
          f"{' with ' + ' '.join(args.set) if args.set else ''} (seed {plan['seed']}): {how}")
    if skipped:
        print(f"skipped {len(skipped)} recorded scale key press"
              f"{'es' * (len(skipped) != 1)} ({'; '.join(skipped)}): "
              f"{' '.join(args.set)} holds for the whole replay (--keep-commands re-applies "
              "them)")
    for t in trials:
        orig, new = t["original"] or {}, t["replay"]
        print(f"trial {t['trial']:<14}  {'original':>12}  {'replay':>12}")
        for k in ("scale", *COMPARED):
            if k == "scale" and k not in orig and k not in new:
                continue
            a = _shown(orig[k]) if k in orig else "-"
            b = _shown(new[k]) if k in new else "-"
            print(f"{k:>22}  {a:>12}  {b:>12}")
        print("  identical" if t["same"] else f"  differs in {', '.join(t['differences'])}")
    beside = Path(out).resolve().parent == Path(args.file).resolve().parent
    print(f"recorded {'beside it' if beside else 'to'}: {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m console.replay``)."""
    parser = argparse.ArgumentParser(prog="teleop replay")
    configure(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
