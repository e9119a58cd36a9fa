"""What a session tells the outside: the UI's snapshot, the run's report, the recording.

``Outputs`` is ``Session``'s part that reads its state into a ``Snapshot`` (the UI), the
``teleop run --json`` report, and the recording's metadata and attachments.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from typing import Any

import numpy as np

from console.errors import EngineError
from console.types import Snapshot, SourceHealth, TaskView, TrialResult

RING = 1 << 17
"""Tick durations kept for the percentiles (≈ 4.4 min at 500 Hz)."""


class Outputs:
    """The session's snapshot, report and recording (a part of ``Session``)."""

    # the Session's state these read
    profile: Any
    registry: Any
    seed: int
    period_s: float
    realtime: bool
    ticks: int
    now_ns: int
    tick_ns: np.ndarray
    _p99_at: int
    _p99_us: float
    overwrite: bool
    governor: Any
    safety: Any
    _call: Any  # Session._call
    _name: Any  # Session._name
    _scales: Any  # Session._scales
    _scale_label: Any  # Session._scale_label
    validity: Any  # Session.validity
    feedback: dict[str, tuple[float, float, float]]  # Session.feedback
    _loop_core: Any  # Session._loop_core
    state: Any
    task: Any
    mapper: Any
    backend: Any
    sources: dict[str, Any]
    sinks: dict[str, Any]
    latest: dict[str, Any]
    fsm: Any
    vibration: tuple[float, float, float]
    deadline_misses: int
    misses: Any
    trial: int
    trial_running: bool
    results: list[Any]
    events: Any
    peaks: Any
    record_path: Any
    recorder: Any
    foxglove: Any
    keyboard: bool
    _workspace: Any
    safety_events: dict[str, int]
    stale_reason: str

    def source_problems(self) -> str:
        """What the sources that are not connected or failing say (``role: why; …``)."""
        problems = []
        for role, src in self.sources.items():
            h = self._call(self._name(src), src.health, self.now_ns, expect=SourceHealth)
            if h is not None and (not h.connected or h.error):
                problems.append(f"{role}: {h.error or 'not connected'}")
        return "; ".join(problems)

    def tick_percentiles(self, recent: int | None = None) -> tuple[float, float]:
        """(p50, p99) tick cost in µs over the kept ticks, or the ``recent`` newest."""
        ticks = self._recent_ticks(RING if recent is None else recent)
        if not len(ticks):
            return 0.0, 0.0
        p50, p99 = np.percentile(ticks, [50, 99])
        return float(p50) / 1e3, float(p99) / 1e3

    def _recent_ticks(self, recent: int) -> np.ndarray:
        """The ``recent`` newest tick durations (ns; fewer before that many ticks)."""
        n, end = min(self.ticks, recent, RING), self.ticks % RING
        return self.tick_ns[end - n:end] if end >= n else np.concatenate(
            (self.tick_ns[end - n:], self.tick_ns[:end]))

    def _recent_p99(self) -> float:
        """The status panel's tick p99 (µs) over the last 1000 ticks, recomputed twice a
        second. ``np.percentile``'s value from one ``np.partition``: in the loop, with its
        caches cold, ``np.percentile`` itself took 0.26-0.66 ms (a 2 ms period)."""
        if self.ticks - self._p99_at >= 250 or self._p99_at == 0:
            self._p99_at = self.ticks
            ticks = self._recent_ticks(1000)
            if len(ticks):
                pos = 0.99 * (len(ticks) - 1)
                i, j = int(pos), min(int(pos) + 1, len(ticks) - 1)
                lo, hi = np.partition(ticks, (i, j))[[i, j]]
                self._p99_us = float(lo + (pos - i) * (hi - lo)) / 1e3
        return self._p99_us

    def snapshot(self) -> Snapshot:
        """The immutable view the UI draws."""
        st = self.state
        assert st is not None
        view = self._call(self._name(self.task), self.task.view, st, expect=TaskView)
        health = tuple(self._call(self._name(s), s.health, self.now_ns, expect=SourceHealth)
                       for s in self.sources.values())
        cmd_target = None
        for sample in self.latest.values():
            if "target" in sample.values:
                cmd_target = _vec3(np.asarray(sample.values["target"]))
        gesture = next((s.gesture for s in self.latest.values() if s.gesture is not None), None)
        return Snapshot(
            t_ns=self.now_ns, mode=self.fsm.mode.value, safety=self.safety, gesture=gesture,
            scales=tuple(self._scales().items()),
            scale_specs=tuple(type(self.mapper).scale_specs),
            force=_vec3(st.force), torque=_vec3(st.torque),
            force_peak=self.peaks.peaks(),
            vibration_hz=self.vibration, feedback=tuple(self.feedback.items()),
            eef=_vec3(st.position),
            target=cmd_target,
            objects=tuple((k, _vec3(v)) for k, v in (view.objects.items() if view else ())),
            goals=tuple((k, _vec4(v)) for k, v in (view.goals.items() if view else ())),
            sources=tuple(h for h in health if h is not None),
            source_names=tuple((r, s.display_name) for r, s in self.sources.items()
                               if s.display_name),
            rejected=tuple(sorted(self.validity.rejected.items())),
            tick_p99_us=self._recent_p99(), deadline_misses=self.deadline_misses,
            recent_misses=tuple(self.misses),
            ticks=self.ticks, trial=self.trial, trial_running=self.trial_running,
            results=tuple(self.results), events=tuple(self.events), log=self.events.lines(),
            recording=str(self.record_path or ""),
            recording_bytes=int(getattr(self.recorder, "bytes_written", 0) or 0),
            live=_live_line(self.recorder),
            profile=self.profile.name, keyboard=self.keyboard, workspace=self._workspace,
            f_threshold_n=self.profile.safety.f_threshold_n, f_max_n=self.profile.safety.f_max_n)

    def report(self, wall_s: float) -> dict[str, Any]:
        """The ``teleop run --json`` object."""
        result = self.results[-1][1] if self.results else self._call(
            self._name(self.task), self.task.result, fallback=TrialResult(
                self.profile.task.plugin, success=False), expect=TrialResult)
        p50, p99 = self.tick_percentiles()
        sim_s = self.ticks * self.period_s
        out: dict[str, Any] = {
            "profile": self.profile.name, "task": self.profile.task.plugin, "seed": self.seed,
            "scale": self._scale_label(), "ticks": self.ticks, "sim_time_s": sim_s,
            "wall_time_s": wall_s, "realtime_factor": sim_s / wall_s if wall_s > 0 else None,
            "deadline_misses": self.deadline_misses if self.realtime else None,
            "tick_p50_us": p50, "tick_p99_us": p99,
            "safety_events": dict(sorted(self.safety_events.items())),
            "rejected_samples": {**dict.fromkeys(self.sources, 0),
                                 **self.validity.rejected},
            "latched": sorted(c.name for c in {*self.safety.latched, *(
                self.governor.latched if self.governor is not None else ())}),
        }
        out.update(result.to_dict())
        if self.stale_reason:
            out["stale_input_reason"] = self.stale_reason
        if self.record_path is not None:
            out["recording"] = str(self.record_path)
            out["recording_dropped"] = int(getattr(self.recorder, "dropped", 0) or 0)
            out["recording_error"] = str(getattr(self.recorder, "error", "") or "")
        if self.foxglove:
            out["foxglove"] = _live_line(self.recorder)
        return out

    # ------------------------------------------------------------------ recording

    def _open_recording(self) -> None:
        from console import __version__
        from console.recording import Recorder

        versions = {"teleop-console": __version__}
        for info in self.registry.infos():
            mod = info.cls.__module__.split(".")[0]
            versions.setdefault(mod, getattr(__import__(mod), "__version__", __version__))
        meta = {"profile_name": self.profile.name, "profile_text": self.profile.text,
                "task": self.profile.task.plugin, "mapper": self.profile.mapper.plugin,
                "operator": str(self.profile.operator.get("name", "")),
                "inputs": ",".join(f"{r}={s.plugin}" for r, s in self.profile.inputs.items()),
                "feedback": ",".join(f"{r}={s.plugin}"
                                     for r, s in self.profile.feedback.items()),
                "profile_sha256": self.profile.sha256, "seed": str(self.seed),
                "versions": versions, "period_s": str(self.period_s),
                "effective_profile": self.profile.effective()}  # replays --set/--task runs
        attachments: dict[str, tuple[str, bytes]] = {}
        for plugin in [*self.sources.values(), self.mapper, self.backend, self.task,
                       *self.sinks.values()]:
            attachments.update(_attachments_of(plugin))
        meta["attachment_sha256"] = {name: hashlib.sha256(data).hexdigest()
                                     for name, (_, data) in sorted(attachments.items())}
        self.recorder = Recorder(self.record_path, metadata=meta, attachments=attachments,
                                 overwrite=self.overwrite, foxglove=self.foxglove,
                                 loop_core=self._loop_core() if self.realtime else None)

    def _log_event(self, kind: str, data: dict) -> None:
        if self.recorder is not None:
            self.recorder.log("/trial/events", self.now_ns, {"event": kind, **data})


def _live_line(recorder: Any) -> str:
    """The live stream as the status panel shows it: where, and how many clients."""
    live = getattr(recorder, "live", None) or {}
    if "error" in live:
        return live["error"]
    if "url" in live:
        n = live["clients"]
        return f"{live['url']}  {n} client{'s' * (n != 1)}"
    return ""


def _vec3(v: Any) -> tuple[float, float, float]:
    """The first three entries of ``v`` as Python floats."""
    return float(v[0]), float(v[1]), float(v[2])


def _vec4(v: Any) -> tuple[float, float, float, float]:
    """The first four entries of ``v`` as Python floats."""
    return float(v[0]), float(v[1]), float(v[2]), float(v[3])


def _attachments_of(plugin: Any) -> Mapping[str, tuple[str, bytes]]:
    """``plugin.attachments()``, checked.

    Raises:
        EngineError: it raised, or returned something else than attachments; the message
            names the plugin.
    """
    from console.engine.guard import is_shutdown, signals_seen
    from console.recording import attachments_problem

    who = f"plugin {type(plugin).name or type(plugin).__name__}"
    before = signals_seen()
    try:
        found = plugin.attachments()
    except BaseException as exc:
        if is_shutdown(exc, before):
            raise
        raise EngineError(f"{who}: attachments() raised {type(exc).__name__}: {exc}") from exc
    problem = attachments_problem(found)
    if problem:
        raise EngineError(f"{who}: attachments(): {problem}")
    return found
