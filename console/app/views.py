"""Pure view models and text renderers for the dashboard panels (no Textual import).

Each panel of the dashboard shows one immutable *view* derived from the engine's
:class:`console.types.Snapshot`. A view is a frozen dataclass so that equal views compare
equal and Textual's reactives repaint a panel only when what it shows has changed (the
snapshot itself changes every tick: its time does). The ``render_*`` functions turn a view
into a :class:`rich.text.Text` of a given width; they are pure and unit-tested.

Units: forces in N, positions in m (robot base frame ``B``: x forward, y left, z up),
times in s, rates in Hz.
"""

from __future__ import annotations

import functools
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rich.console import Group, JustifyMethod
from rich.table import Table
from rich.text import Span, Text

from console.types import (
    LATCHING,
    GestureReading,
    LogLine,
    Snapshot,
    SourceHealth,
    Status,
    TrialResult,
)

STALE_AGE_S = 0.1
"""A source whose newest sample is older than this (s) is shown as stale (DESIGN §6)."""

MODE_STYLES = {
    "STANDBY": "bold white",
    "COARSE": "bold green",
    "FINE": "bold cyan",
    "SINGLE_AXIS": "bold magenta",
    "CLUTCH": "bold yellow",
    "ROTATION": "bold blue",
    "REPRODUCTION": "bold bright_magenta",
}


# ----------------------------------------------------------------------------- mode


@dataclass(frozen=True, slots=True)
class ModeView:
    """The FSM state, the governor's latches and the trial / driving state."""

    mode: str = "STANDBY"
    latched: tuple[str, ...] = ()
    stale: bool = False
    trial: int = 0
    trial_running: bool = False
    keyboard: bool = False
    profile: str = ""

    @classmethod
    def from_snapshot(cls, snap: Snapshot) -> ModeView:
        """The mode panel's view of ``snap``; latches in severity order (most severe first)."""
        latched = tuple(s.name for s in sorted(snap.safety.latched, reverse=True))
        stale = snap.safety.code == Status.STALE_INPUT or Status.STALE_INPUT in snap.safety.active
        return cls(snap.mode, latched, stale, snap.trial, snap.trial_running, snap.keyboard,
                   snap.profile)


def render_mode(view: ModeView, engine: str = "running", lines: int = 3,
                switching: str = "") -> Text:
    """Mode with latch badges beside it (reverse red: unmistakable).

    A latched stop is the state: the mode is then drawn grey and "held" (never a green
    COARSE beside a red ESTOP). ``engine`` is ``"starting"``, ``"running"`` or ``"died"``
    (then an ENGINE DOWN badge). ``lines`` < 3: the badges, then the trial and
    keyboard driving on one line (the profile is in the panel's title); ``switching``
    names the profile a switch is starting.
    """
    text = Text()
    if view.latched or engine == "died":
        text.append(f" {view.mode} held ", style="bold black on grey50")
    else:
        text.append(f" {view.mode} ", style=MODE_STYLES.get(view.mode, "bold") + " reverse")
    for name in view.latched:
        text.append(" ")
        text.append(f" {name} ", style="bold white on red")
    if view.stale:
        text.append(" ")
        text.append(" STALE_INPUT ", style="bold black on yellow")
    if engine == "died":
        text.append(" ")
        text.append(" ENGINE DOWN ", style="bold white on red")
    text.append("\n")
    if lines < 3 and (switching or engine == "starting"):  # the one thing to say
        text.append(f"switching to {switching}…" if switching else "engine starting…",
                    style="bold italic yellow")
        return text
    if view.trial_running:
        text.append(f"trial {view.trial} ", style="bold")
        text.append("● running", style="bold green")
    elif view.trial:
        text.append(f"trial {view.trial} ", style="bold")
        text.append("done" + (" — t starts the next" if lines >= 3 else ""), style="dim")
    else:
        text.append("no trial yet" + (" — t starts one" if lines >= 3 else ""), style="dim")
    text.append("\n" if lines >= 3 else "  ")
    if view.profile and lines >= 3:
        text.append("profile ", style="dim")
        text.append(view.profile, style="bold")
        text.append("   ")
    text.append("keyboard driving " if lines >= 3 else "driving ", style="dim")
    text.append("ON" if view.keyboard else "off", style="bold yellow" if view.keyboard else "dim")
    if switching:
        text.append(f"   switching to {switching}…", style="bold italic yellow")
    elif engine == "starting":
        text.append("   engine starting…", style="italic yellow")
    return text


# -------------------------------------------------------------------------- gesture


@dataclass(frozen=True, slots=True)
class GestureView:
    """The left-hand classifier's reading (None when the scheme has no gestures)."""

    reading: GestureReading | None = None
    disconnected: tuple[tuple[str, str], ...] = ()
    """Sources that are not connected: (role, why)."""

    @classmethod
    def from_snapshot(cls, snap: Snapshot) -> GestureView:
        """The gesture panel's view of ``snap``."""
        return cls(snap.gesture, tuple((s.name, s.error) for s in snap.sources
                                       if not s.connected))


def render_gesture(view: GestureView, width: int = 40, lines: int = 2) -> Text:
    """Label and name, log-likelihood against ``p0`` ("rejected" when 0), debounce bar
    (``lines`` 1: the label and the count only). No reading while a source is not
    connected says which and why."""
    g = view.reading
    text = Text()
    if g is None and view.disconnected:
        role, why = view.disconnected[0]
        text.append(f"no gesture: {role} disconnected", style="bold red")
        if why:
            text.append(f" — {why}", style="red")
        return text
    if g is None:
        text.append("no gesture source in this profile", style="dim")
        return text
    if g.label == 0 and not math.isfinite(g.log_likelihood):
        text.append(g.name or "rejected", style="bold yellow")
    elif g.label == 0:
        text.append("rejected", style="bold yellow")
        text.append(f"   LL {g.log_likelihood:.1f} < p0 {g.p0:.1f} nats", style="dim")
        if g.name:  # why nothing is accepted, e.g. the model does not fit this hand
            text.append(f"\n{g.name}", style="yellow")
    else:
        text.append(f"{g.label} ", style="bold")
        text.append(g.name or "?", style="bold cyan")
        text.append(f"   LL {g.log_likelihood:.1f} ≥ p0 {g.p0:.1f} nats")
    n = max(1, g.debounce_frames)
    held = min(g.debounce, n)
    acts = g.label != 0 and g.debounce >= n
    if lines < 2:
        text.append(f"   debounce {held}/{n}" + (" acts" if acts else ""),
                    style="bold green" if acts else "dim")
        return text
    text.append("\n")
    cells = max(1, min(n, width - 22))
    filled = round(cells * held / n)
    text.append("debounce ")
    text.append("■" * filled, style="bold green" if acts else "green")
    text.append("□" * (cells - filled), style="dim")
    text.append(f" {held}/{n}")
    if acts:
        text.append(" acts", style="bold green")
    return text


# --------------------------------------------------------------------------- scales


from console.app.scaleview import ScalesView, render_scales  # noqa: E402,F401 - the panels'

# --------------------------------------------------------------------------- forces


@dataclass(frozen=True, slots=True)
class ForcesView:
    """Contact force in ``B`` (N), the gate and stop thresholds (N), vibration (Hz)."""

    force: tuple[float, ...] = (0.0, 0.0, 0.0)  # (3,)
    vibration_hz: tuple[float, ...] = (0.0, 0.0, 0.0)  # (3,)
    f_threshold_n: float = 40.0
    f_max_n: float = 70.0
    feedback: tuple[tuple[str, tuple[int, ...]], ...] = ()
    """With two sinks or more: each sink's output by role (Hz, rounded)."""
    peak: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)  # (4,)
    """The largest |Fx|, |Fy|, |Fz|, |F| of the last 2 s (N; the engine's, every tick)."""

    @classmethod
    def from_snapshot(cls, snap: Snapshot) -> ForcesView:
        """The forces panel's view of ``snap`` (values rounded to 0.1 N / 1 Hz for display)."""
        sinks = tuple((r, tuple(round(v) for v in hz)) for r, hz in snap.feedback)
        return cls(tuple(round(f, 1) for f in snap.force),
                   tuple(round(v) for v in snap.vibration_hz),
                   snap.f_threshold_n, snap.f_max_n, sinks if len(sinks) > 1 else (),
                   tuple(round(p, 1) for p in snap.force_peak))


def _level_style(mag: float, f_threshold: float, f_max: float) -> str:
    return "red" if mag >= f_max else "yellow" if mag >= f_threshold else "green"


def force_bar(value: float, f_threshold: float, f_max: float, cells: int,
              peak: float = 0.0) -> Text:
    """One bar of ``cells`` characters for |value| on ``[0, 1.2 f_max]`` N.

    The gate column (``f_threshold``) is drawn ``╎`` and the stop column (``f_max``) ``┃``
    where the bar does not cover them; the fill is green below the gate, yellow from the
    gate and red from the stop. ``peak`` (N, held) is a ``▌`` in its level's colour at the
    last column it reaches, when the bar does not cover it.
    """
    cells = max(4, cells)
    full = 1.2 * f_max
    mag = abs(value) if math.isfinite(value) else full
    filled = min(cells, round(cells * mag / full))
    gate_col = min(cells - 1, int(cells * f_threshold / full))
    stop_col = min(cells - 1, int(cells * f_max / full))
    color = _level_style(mag, f_threshold, f_max)
    track = ["█"] * filled + ["·"] * (cells - filled)
    marks = {col: style for col, ch, style in ((gate_col, "╎", "bold yellow"),
                                                (stop_col, "┃", "bold red")) if col >= filled}
    track[gate_col] = "╎" if gate_col in marks else track[gate_col]
    track[stop_col] = "┃" if stop_col in marks else track[stop_col]
    peak = abs(peak) if math.isfinite(peak) else full
    peak_col = min(cells - 1, max(0, round(cells * peak / full) - 1))
    if peak > 0 and peak_col >= filled:
        track[peak_col] = "▌"
        marks[peak_col] = "bold " + _level_style(peak, f_threshold, f_max)
    spans = [Span(0, filled, color)] if filled else []
    start = filled
    for col in sorted(marks):  # dim track between the marks, marks in their own style
        if col > start:
            spans.append(Span(start, col, "dim"))
        spans.append(Span(col, col + 1, marks[col]))
        start = col + 1
    if start < cells:
        spans.append(Span(start, cells, "dim"))
    return Text("".join(track), spans=spans)


def render_forces(view: ForcesView, width: int = 40, vibration: bool = True) -> Text:
    """Fx, Fy, Fz and |F| bars with the gate, the stop and the 2 s peak marked, the legend
    with |F|'s peak, then (``vibration``) the vibration line."""
    fx, fy, fz = view.force
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    cells = max(8, width - 14)
    text = Text()
    for i, (label, value) in enumerate((("Fx", fx), ("Fy", fy), ("Fz", fz), ("|F|", norm))):
        text.append(f"{label:<3} ", style="bold")
        text.append(f"{value:+6.1f} N " if label != "|F|" else f"{value:6.1f} N ")
        text.append(force_bar(value, view.f_threshold_n, view.f_max_n, cells, view.peak[i]))
        text.append("\n")
    text.append(f"╎ gate {view.f_threshold_n:g} N ", style="yellow")
    text.append(f"┃ stop {view.f_max_n:g} N ", style="red")
    text.append(f"▌ peak {view.peak[3]:.1f} N",
                style=_level_style(view.peak[3], view.f_threshold_n, view.f_max_n))
    if not vibration:
        return text
    text.append("\n")
    for i, (role, (vx, vy, vz)) in enumerate(view.feedback or (("", view.vibration_hz),)):
        text.append(("\n" if i else "") + (f"{role} " if role else "vibration "), style="dim")
        text.append(f"x {vx:g} Hz  y {vy:g} Hz  z {vz:g} Hz")
    return text


# --------------------------------------------------------------------------- safety


@dataclass(frozen=True, slots=True)
class SafetyView:
    """The governor's status and the newest safety / mode events (newest last)."""

    code: str = "OK"
    message: str = ""
    active: tuple[str, ...] = ()
    latched: tuple[str, ...] = ()
    events: tuple[str, ...] = ()

    @classmethod
    def from_snapshot(cls, snap: Snapshot) -> SafetyView:
        """The safety panel's view of ``snap``."""
        s = snap.safety
        return cls(s.code.name, s.message,
                   tuple(c.name for c in sorted(s.active, reverse=True) if c != s.code),
                   tuple(c.name for c in sorted(s.latched, reverse=True)), tuple(snap.events))


def _code_style(name: str) -> str:
    code = Status[name]
    if code in LATCHING:
        return "bold white on red"
    if code >= Status.HALT_SINGULARITY:
        return "bold yellow"
    if code == Status.OK:
        return "bold green"
    return "yellow"


def render_safety(view: SafetyView, lines: int = 6, width: int = 60) -> Text:
    """Status code and its full reason (wrapped, never cut: the cause of a stop), other
    active codes and latches, then as many of the newest events as fit.

    The other lines are cut to ``width`` (ellipsis) so that the history keeps its length;
    the log panel has them in full.
    """
    width = max(8, width)
    head = Text()
    head.append(f" {view.code} ", style=_code_style(view.code))
    if view.message:
        head.append(f" {view.message}")
    rest: list[Text] = []
    if view.active:
        rest.append(Text.assemble(("also: ", "dim"), (", ".join(view.active), "yellow")))
    if view.latched:
        rest.append(Text.assemble(("latched: ", "dim"), (", ".join(view.latched), "bold red"),
                                  ("  (r recovers)", "dim")))
    used = -(-head.cell_len // width) + len(rest)
    room = max(0, lines - used)
    if not view.events and room:
        rest.append(Text("no events yet", style="dim"))
    for event in view.events[-room:] if room else ():
        rest.append(Text(event, style="red" if any(c in event for c in (
            "ESTOP", "FORCE_STOP", "PLUGIN_FAULT", "ROBOT_FAULT")) else ""))
    for line in rest:
        line.truncate(width, overflow="ellipsis")
    return Text("\n").join([head, *rest])


# ----------------------------------------------------------------------- scoreboard


@dataclass(frozen=True, slots=True)
class ScoreRow:
    """One row of the Table 6 scoreboard."""

    ratio: str
    trial: int
    touch: int
    boundary: str
    time: str
    best: bool = False
    success: bool | None = None


def format_mmss(seconds: float | None) -> str:
    """``mm:ss`` (rounded to the second), ``--:--`` when None or not finite."""
    if seconds is None or not math.isfinite(seconds):
        return "--:--"
    total = round(seconds)
    return f"{total // 60:02d}:{total % 60:02d}"


def score_rows(results: Sequence[tuple[str, TrialResult]]) -> tuple[ScoreRow, ...]:
    """Table 6 rows: trials numbered within their scale label (ratio), the best of each
    ratio marked (``console.trials.Scoreboard``'s ranking)."""
    from console.trials import Scoreboard

    return tuple(ScoreRow(r.scale, r.trial, r.touch, "Out" if r.boundary else "In",
                          "stopped" if r.time_s is None else format_mmss(r.time_s), r.best,
                          r.success) for r in Scoreboard(results).rows())


@dataclass(frozen=True, slots=True)
class ScoreboardView:
    """The session's finished trials (Table 6 layout) and whether one is running."""

    rows: tuple[ScoreRow, ...] = ()
    running: int = 0  # trial number in progress (0 = none)
    scale: str = "ratio"
    """What the first column's labels are (``scale_header``; the panel's title says it)."""

    @classmethod
    def from_snapshot(cls, snap: Snapshot) -> ScoreboardView:
        """The scoreboard's view of ``snap``."""
        return cls(score_rows(snap.results), snap.trial if snap.trial_running else 0,
                   scale_header(snap.scale_specs))


def scale_header(specs: Sequence[Any]) -> str:
    """``ratio <label>:<label>`` for the mapper's first declared ratio (in its declared
    order: what its trials' labels are), else ``ratio`` (Table 6's word for the scale)."""
    labels = {s.name: s.label for s in specs}
    for s in specs:
        if s.ratio_with in labels:
            return f"ratio {s.label}:{labels[s.ratio_with]}"
    return "ratio"


SCORE_LEGEND = "* best per ratio (violations, time)"
"""What the scoreboard's mark means (its last line when there is room, and the help)."""


def render_scoreboard(view: ScoreboardView, lines: int = 8, legend: bool = False,
                      width: int = 80) -> Table | Group:
    """The paper's Table 6 columns: ratio, trial, touch, boundary, time; best marked ``*``.

    When there are more trials than ``lines`` − 1 rows, the newest are shown (the best
    rows are kept first). ``legend`` adds :data:`SCORE_LEGEND` as the last line. Below 44 cells
    the headers are short (``#``, ``bound``).
    """
    table = Table(expand=False, box=None, padding=(0, 1), show_edge=False,
                  header_style="bold dim")
    short = width < 44
    columns: tuple[tuple[str, JustifyMethod], ...] = (
        ("ratio", "left"), ("#" if short else "trial", "right"), ("touch", "right"),
        ("bound" if short else "boundary", "center"), ("time", "right"), ("", "left"))
    for name, justify in columns:
        table.add_column(name, justify=justify, no_wrap=True)
    if legend:
        lines -= 1
    rows = list(view.rows)
    room = max(1, lines - 1 - (1 if view.running else 0))
    if len(rows) > room:
        best = [r for r in rows if r.best][-room:]
        newest = [r for r in rows if not r.best][-(room - len(best)):] if room > len(best) else []
        rows = sorted(best + newest, key=lambda r: view.rows.index(r))
    for r in rows:
        style = "bold green" if r.best else ("red" if r.success is False else "")
        table.add_row(r.ratio, str(r.trial), str(r.touch),
                      Text(r.boundary, style="red" if r.boundary == "Out" else ""),
                      r.time, "*" if r.best else "", style=style)
    if view.running:
        table.add_row("", str(view.running), "", "", Text("running", style="green"), "")
    empty = Text("no trials yet — t starts one", style="dim") if not (
        view.rows or view.running) else None
    parts = [table] + ([empty] if empty else [])
    if legend:
        parts.append(Text(SCORE_LEGEND, style="dim", no_wrap=True, overflow="ellipsis"))
    return Group(*parts) if len(parts) > 1 else table


# --------------------------------------------------------------------------- status


@dataclass(frozen=True, slots=True)
class StatusView:
    """Sources' health, engine timing and the recording."""

    sources: tuple[SourceHealth, ...] = ()
    tick_p99_us: float = 0.0
    deadline_misses: int = 0
    ticks: int = 0
    recording: str = ""
    recording_bytes: int = 0
    names: tuple[tuple[str, str], ...] = ()
    """Role -> the source's declared display name."""
    rejected: tuple[tuple[str, int], ...] = ()
    """Samples the engine rejected per source role (INVALID_INPUT), roles with any."""
    live: str = ""
    """The Foxglove live stream (URL and clients), "" when off."""

    @classmethod
    def from_snapshot(cls, snap: Snapshot) -> StatusView:
        """The status panel's view of ``snap`` (rates to 1 Hz, ages to 1 ms, sizes to 1 kB)."""
        sources = tuple(
            SourceHealth(s.name, round(s.rate_hz), round(s.age_s, 3) if math.isfinite(s.age_s)
                         else s.age_s, s.drops, s.connected, s.error, s.note)
            for s in snap.sources)
        return cls(sources, round(snap.tick_p99_us), snap.deadline_misses, snap.ticks,
                   snap.recording, snap.recording_bytes // 1024 * 1024, snap.source_names,
                   snap.rejected, snap.live)


def source_is_bad(s: SourceHealth) -> bool:
    """True when the row should be red: disconnected, failing, or its sample is stale."""
    return (not s.connected) or bool(s.error) or not (s.age_s <= STALE_AGE_S)


def format_bytes(n: int) -> str:
    """Human-readable size (B, kB, MB, GB; powers of 1024)."""
    size = float(n)
    for unit in ("B", "kB", "MB", "GB"):
        if size < 1024 or unit == "GB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1024
    return f"{size:.1f} GB"


def render_status(view: StatusView, width: int = 50, compact: bool = False) -> Text:
    """One row per source (red when disconnected or stale; the samples the engine
    rejected after its link), engine timing, recording. A source's error that its row
    cannot hold follows the rows in full (wrapped). ``compact``: no header, short rows."""
    text = Text()
    rejected = dict(view.rejected)
    if not compact:
        text.append(f"{'source':<10}{'rate':>7}{'age':>9}{'drops':>7}  link\n",
                    style="bold dim")
    if not view.sources:
        text.append("no sources yet\n", style="dim")
    names = dict(view.names)
    errors: list[Text] = []
    for s in view.sources:
        bad = source_is_bad(s)
        age = f"{s.age_s * 1000:.0f} ms" if math.isfinite(s.age_s) else "never"
        link = "ok" if s.connected else "DISCONNECTED"
        if s.connected and not (s.age_s <= STALE_AGE_S):
            link = "STALE"
        if s.name in names:
            link = f"{link} · {names[s.name]}"
        if rejected.get(s.name):
            link = f"{link}, {rejected[s.name]} rejected"
        if s.error:
            link = f"{link}: {s.error}"
        elif s.note:
            link = f"{link} · {s.note}"
        cols = (f"{s.name[:9]:<10}{s.rate_hz:>4.0f} Hz{age:>9}{s.drops:>7}  " if not compact
                else f"{s.name[:9]:<10}{s.rate_hz:>3.0f} Hz {age:>6} ")
        row = Text(cols + link, style="bold white on red" if bad else "")
        if s.error and row.cell_len > max(width, 20):
            errors.append(Text(f"{s.name}: {s.error}", style="bold red"))
        row.truncate(max(width, 20), overflow="ellipsis")
        text.append(row)
        text.append("\n")
    for line in errors:
        text.append(line)
        text.append("\n")
    pct = 100.0 * view.deadline_misses / view.ticks if view.ticks else 0.0
    text.append("" if compact else "engine ", style="dim")
    text.append(f"p99 {view.tick_p99_us:.0f} µs  missed {pct:.2f} % ({view.deadline_misses})"
                if compact else f"p99 {view.tick_p99_us:.0f} µs  missed "
                f"{view.deadline_misses}/{view.ticks} ({pct:.2f} %)",
                style="bold red" if pct > 1.0 else "")
    text.append("\n")
    text.append("rec ", style="dim")
    if view.recording:
        room = max(10, width - 16)
        path = view.recording if len(view.recording) <= room else "…" + view.recording[-room + 1:]
        text.append(path)
        text.append(f"  {format_bytes(view.recording_bytes)}", style="bold")
    else:
        text.append("off", style="dim")
    if view.live:
        text.append("\nfoxglove ", style="dim")
        text.append(view.live)
    return text


# ------------------------------------------------------------------------ workspace


@dataclass(frozen=True, slots=True)
class WorkspaceView:
    """Positions shown in the top-down and side views (m, ``B``), rounded to 1 mm."""

    eef: tuple[float, float, float] = (0.0, 0.0, 0.0)
    target: tuple[float, float, float] | None = None
    objects: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    goals: tuple[tuple[str, tuple[float, float, float, float]], ...] = ()
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    @classmethod
    def from_snapshot(cls, snap: Snapshot) -> WorkspaceView:
        """The workspace panel's view of ``snap``."""

        def mm(v: Sequence[float]) -> Any:  # the tuple of v's length (3, or 4 for goals)
            return tuple(round(float(x), 3) for x in v)

        bounds = snap.workspace
        if bounds is not None:
            bounds = (mm(bounds[0]), mm(bounds[1]))
        return cls(mm(snap.eef), mm(snap.target) if snap.target is not None else None,
                   tuple((n, mm(p)) for n, p in snap.objects),
                   tuple((n, mm(g)) for n, g in snap.goals), bounds)


class Extent:
    """A view box that only grows (so the drawing does not jump), in m, per axis of ``B``."""

    MARGIN = 0.1
    MIN_SPAN = 0.4

    def __init__(self) -> None:
        self.lo: list[float] | None = None
        self.hi: list[float] | None = None

    def include(self, view: WorkspaceView) -> None:
        """Grow to hold every point of ``view`` (goal discs by their radius) with a margin."""
        pts: list[tuple[float, float, float, float]] = [(*view.eef, 0.0)]
        if view.target is not None:
            pts.append((*view.target, 0.0))
        pts += [(*p, 0.0) for _, p in view.objects]
        pts += [tuple(g) for _, g in view.goals]  # type: ignore[misc]
        if view.bounds is not None:
            pts += [(*view.bounds[0], 0.0), (*view.bounds[1], 0.0)]
        for x, y, z, r in pts:
            if not all(math.isfinite(v) for v in (x, y, z, r)):
                continue
            lo = [x - r - self.MARGIN, y - r - self.MARGIN, z - self.MARGIN]
            hi = [x + r + self.MARGIN, y + r + self.MARGIN, z + self.MARGIN]
            if view.bounds is not None:
                lo = [min(a, b) for a, b in zip(lo, view.bounds[0], strict=True)]
                hi = [max(a, b) for a, b in zip(hi, view.bounds[1], strict=True)]
            if self.lo is None or self.hi is None:
                self.lo, self.hi = lo, hi
            else:
                self.lo = [min(a, b) for a, b in zip(self.lo, lo, strict=True)]
                self.hi = [max(a, b) for a, b in zip(self.hi, hi, strict=True)]
        if self.lo is not None and self.hi is not None:
            for i in range(3):
                span = self.hi[i] - self.lo[i]
                if span < self.MIN_SPAN:
                    pad = (self.MIN_SPAN - span) / 2
                    self.lo[i] -= pad
                    self.hi[i] += pad

    def box(self, axes: tuple[int, int]) -> tuple[float, float, float, float]:
        """``(h_lo, h_hi, v_lo, v_hi)`` for the horizontal and vertical axis indices."""
        lo = self.lo or [-0.5, -0.5, -0.5]
        hi = self.hi or [0.5, 0.5, 0.5]
        h, v = axes
        return lo[h], hi[h], lo[v], hi[v]


CELL_ASPECT = 2.0
"""A terminal cell is about twice as tall as it is wide."""


def plane_metres_per_col(box: tuple[float, float, float, float], cols: int, rows: int
                         ) -> float:
    """Smallest metres per column (rows are ``CELL_ASPECT`` times that) that fits ``box``."""
    h_lo, h_hi, v_lo, v_hi = box
    return max((h_hi - h_lo) / max(1, cols), (v_hi - v_lo) / (CELL_ASPECT * max(1, rows)))


def _plane_scale(box: tuple[float, float, float, float], cols: int, rows: int,
                 m: float | None = None) -> tuple[float, float, float]:
    """Metres per column (rows are ``CELL_ASPECT`` times that) and the centred origin."""
    h_lo, h_hi, v_lo, v_hi = box
    if m is None:
        m = plane_metres_per_col(box, cols, rows)
    h0 = (h_lo + h_hi) / 2 - m * cols / 2
    v0 = (v_lo + v_hi) / 2 - CELL_ASPECT * m * rows / 2
    return m, h0, v0


def render_plane(view: WorkspaceView, extent: Extent, axes: tuple[int, int], cols: int,
                 rows: int, title: str, m: float | None = None) -> list[Text]:
    """One orthographic view as ``rows`` lines of ``cols`` cells (equal metres per axis).

    The horizontal axis grows to the right and the vertical axis upwards; ``m`` (metres per
    column) defaults to the smallest that fits the extent. Goals are drawn as
    circles (``○``) in the top view and as a bar (``═``) at their height in the side view;
    objects ``●``, the operator's target ``×``, the EEF ``◆`` (drawn last: on top).
    """
    cols, rows = max(4, cols), max(2, rows)
    m, h0, v0 = _plane_scale(extent.box(axes), cols, rows, m)
    # Plain characters per row plus a style per marked cell: cheap to build at 30 Hz.
    chars = [["·" if (c % 5 == 0 and r % 3 == 0) else " " for c in range(cols)]
             for r in range(rows)]
    marks: dict[tuple[int, int], str] = {}
    h, v = axes
    top = axes == (0, 1)

    def cell(p: Sequence[float]) -> tuple[int, int] | None:
        if not (math.isfinite(p[h]) and math.isfinite(p[v])):
            return None
        c = int((p[h] - h0) / m)
        r = rows - 1 - int((p[v] - v0) / (CELL_ASPECT * m))
        return (c, r) if 0 <= c < cols and 0 <= r < rows else None

    def put(p: Sequence[float], ch: str, style: str) -> None:
        at = cell(p)
        if at is not None:
            chars[at[1]][at[0]] = ch
            marks[(at[1], at[0])] = style

    for _, (gx, gy, gz, gr) in view.goals:
        if top:
            steps = max(16, int(2 * math.pi * gr / m) * 2)
            for k in range(steps):
                a = 2 * math.pi * k / steps
                put((gx + gr * math.cos(a), gy + gr * math.sin(a), gz), "○", "green")
        else:
            n = max(1, int(2 * gr / m))
            for k in range(n + 1):
                put((gx - gr + 2 * gr * k / n, gy, gz), "═", "green")
    for _, p in view.objects:
        put(p, "●", "bold yellow")
    if view.target is not None:
        put(view.target, "×", "bold magenta")
    put(view.eef, "◆", "bold cyan")
    eef_cell = cell(view.eef)
    label = title[:cols]
    if label:
        chars[0][:len(label)] = list(label)
    note = "EEF out of view" if eef_cell is None else ""
    if note:
        chars[-1][:len(note)] = list(note[:cols])
    lines = []
    for r, row in enumerate(chars):
        skip = len(label) if r == 0 else len(note) if r == rows - 1 else 0
        spans = [Span(c, c + 1, marks.get((r, c), "dim")) for c in range(skip, cols)
                 if (r, c) in marks or row[c] == "·"]
        if r == 0 and label:
            spans.insert(0, Span(0, len(label), "bold dim"))
        if r == rows - 1 and note:
            spans.insert(0, Span(0, len(note), "bold red"))
        lines.append(Text("".join(row), spans=spans))
    return lines


def render_workspace(view: WorkspaceView | None, extent: Extent, width: int, height: int
                     ) -> Text:
    """Top-down (x→, y↑) and side (x→, z↑) views, side by side when wide, stacked when tall.

    Both views use the same metres per column, so x lines up between them (orthographic
    projection). The last line is a legend and the box the views span. ``view`` None (no
    snapshot yet) draws a placeholder.
    """
    if view is None:
        return Text("waiting for the engine's first snapshot…", style="dim italic")
    extent.include(view)
    body_h = max(2, height - 1)
    side_by_side = width >= 2 * body_h * CELL_ASPECT or width >= 70
    if side_by_side:
        cols = max(4, (width - 3) // 2)
        shape = ((cols, body_h), (cols, body_h))
    else:
        top_h = max(2, body_h // 2)
        shape = ((width, top_h), (width, max(2, body_h - top_h - 1)))
    m = max(plane_metres_per_col(extent.box((0, 1)), *shape[0]),
            plane_metres_per_col(extent.box((0, 2)), *shape[1]))
    a = render_plane(view, extent, (0, 1), *shape[0], "top x→ y↑", m)
    b = render_plane(view, extent, (0, 2), *shape[1], "side x→ z↑", m)
    if side_by_side:
        lines = [Text.assemble(la, Text(" │ ", style="dim"), lb) for la, lb in zip(a, b,
                                                                                   strict=True)]
    else:
        lines = [*a, Text("─" * width, style="dim"), *b]
    legend = Text.assemble(("◆", "bold cyan"), " eef  ", ("●", "bold yellow"), " object  ",
                           ("○", "green"), " goal  ", ("×", "bold magenta"), " target  ")
    lo = extent.lo or [0, 0, 0]
    hi = extent.hi or [0, 0, 0]
    legend.append(f"x {lo[0]:.2f}…{hi[0]:.2f}  y {lo[1]:.2f}…{hi[1]:.2f}  "
                  f"z {lo[2]:.2f}…{hi[2]:.2f} m", style="dim")
    legend.truncate(width)
    return Text("\n").join([*lines, legend])


# ------------------------------------------------------------------------------ log


ORIGIN_STYLES = {"key": "bold cyan", "gesture": "bold magenta", "governor": "bold red",
                 "engine": "bold blue", "device": "bold yellow", "recording": "bold green"}
"""How each log origin (``console.types.LOG_ORIGINS``) is marked."""


def format_session_time(t_s: float) -> str:
    """``m:ss.s`` of session time (s)."""
    t = max(0.0, t_s) if math.isfinite(t_s) else 0.0
    minutes, seconds = divmod(round(t, 1), 60.0)
    return f"{int(minutes)}:{seconds:04.1f}"


def log_text(line: LogLine) -> Text:
    """One log line: session time, origin, the full message."""
    text = Text(f"{format_session_time(line.t_s):>7} ", style="dim")
    text.append(f"{line.origin:<9} ", style=ORIGIN_STYLES.get(line.origin, "bold"))
    text.append(line.text, style="red" if line.origin == "governor" and any(
        c in line.text for c in ("ESTOP", "FORCE_STOP")) or "PLUGIN_FAULT" in line.text else "")
    return text


@functools.cache
def _wrap_console() -> Any:
    """A console only for measuring and wrapping text (never printed to)."""
    from rich.console import Console

    return Console(width=200, color_system=None, legacy_windows=False, file=io.StringIO())


LOG_INDENT = 18
"""Cells before a log line's message (time and origin)."""


def render_log(lines: Sequence[LogLine], width: int = 60, height: int = 8) -> Text:
    """The newest lines that fit ``height`` rows of ``width`` cells, each in full: a line
    longer than the width wraps onto the next rows under its message."""
    width = max(LOG_INDENT + 8, width)
    if not lines:
        return Text("no events yet", style="dim")
    console = _wrap_console()
    rows: list[Text] = []
    for line in reversed(lines):
        text = log_text(line)
        head, message = text[:LOG_INDENT], text[LOG_INDENT:]
        wrapped = list(message.wrap(console, width - LOG_INDENT, overflow="fold"))
        parts = [head + wrapped[0]] + [Text(" " * LOG_INDENT) + w for w in wrapped[1:]]
        if rows and len(rows) + len(parts) > height:
            break  # whole lines only, but always the newest
        rows[:0] = parts
    return Text("\n").join(rows[-height:])
