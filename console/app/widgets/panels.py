"""The dashboard's panels (DESIGN §17: attributes down, typed reactives).

Every panel holds one frozen view (``console.app.views``) in a typed reactive. The
dashboard sets it from each new snapshot with :meth:`Panel.show`; since views compare by
value, a panel repaints only when what it shows changed. Panels post nothing and touch no
engine: they only draw.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import ClassVar

from rich.console import RenderableType
from textual.reactive import reactive
from textual.widget import Widget

from console.app import views
from console.types import LogLine, Snapshot


class Panel(Widget):
    """Base of the dashboard panels: a titled box drawing :attr:`view`."""

    TITLE: ClassVar[str] = ""
    VIEW: ClassVar[type] = object
    MIN_INTERVAL_S: ClassVar[float] = 0.0
    """Panels of slowly read text (rates, ages) update at most this often (s)."""

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.border_title = self.TITLE
        self._shown_at = -1e9

    def show(self, snapshot: Snapshot, *, force: bool = False) -> None:
        """Set :attr:`view` from ``snapshot`` (a repaint follows only if the view changed).

        At most once per :attr:`MIN_INTERVAL_S` unless ``force``.
        """
        now = time.monotonic()
        if not force and now - self._shown_at < self.MIN_INTERVAL_S:
            return
        self._shown_at = now
        self.view = self.VIEW.from_snapshot(snapshot)  # type: ignore[attr-defined]


class ModePanel(Panel):
    """``#mode``: the FSM state with the governor's latches beside it."""

    TITLE = "mode"
    VIEW = views.ModeView

    view: reactive[views.ModeView] = reactive(views.ModeView)
    """What the panel shows: mode, latches, stale input, trial and keyboard state."""

    engine: reactive[str] = reactive("starting")
    """Engine state: ``"starting"``, ``"running"`` or ``"died"``."""

    switching: reactive[str] = reactive("")
    """The profile a switch is starting ("" when none)."""

    def watch_view(self, view: views.ModeView) -> None:
        """The profile's name in the title (the narrow layout has no line for it)."""
        self.border_title = f"mode · {view.profile}" if view.profile else self.TITLE

    def render(self) -> RenderableType:
        """The mode line, the trial line and the keyboard-driving line (two lines when the
        panel has only two)."""
        return views.render_mode(self.view, self.engine, self.content_size.height or 3,
                                 self.switching)


class GesturePanel(Panel):
    """``#gesture``: current label and name, log-likelihood vs ``p0``, debounce progress."""

    TITLE = "gesture"
    VIEW = views.GestureView

    view: reactive[views.GestureView] = reactive(views.GestureView)
    """The classifier's latest reading (None reading: no gesture source)."""

    def render(self) -> RenderableType:
        """Label line and debounce bar."""
        size = self.content_size
        return views.render_gesture(self.view, size.width or 40, size.height or 2)


class ScalesPanel(Panel):
    """``#scales``: the active scale factors and the keys that change them."""

    TITLE = "scales"
    VIEW = views.ScalesView

    view: reactive[views.ScalesView] = reactive(views.ScalesView)
    """The scale factors in display order."""

    def render(self) -> RenderableType:
        """``eps_a : eps_l`` (order written out) and/or ``s``."""
        return views.render_scales(self.view, show_keys=(self.content_size.height or 2) > 1)


class ForcesPanel(Panel):
    """``#forces``: Fx, Fy, Fz, |F| bars with the gate and stop marked; vibration."""

    TITLE = "force / feedback"
    VIEW = views.ForcesView

    view: reactive[views.ForcesView] = reactive(views.ForcesView)
    """Force in B (N), thresholds (N), vibration frequency per axis (Hz)."""

    def watch_view(self, old: views.ForcesView, new: views.ForcesView) -> None:
        """One more line per feedback sink past the first (the stylesheet's 8 for one)."""
        if len(new.feedback) != len(old.feedback):
            self.styles.height = 8 + max(0, len(new.feedback) - 1)

    def render(self) -> RenderableType:
        """Four bars, the threshold legend and (when there is room) the vibration line."""
        size = self.content_size
        return views.render_forces(self.view, size.width or 40, (size.height or 6) > 5)


class SafetyPanel(Panel):
    """``#safety``: the governor's status code and a short history of events."""

    TITLE = "safety"
    VIEW = views.SafetyView

    view: reactive[views.SafetyView] = reactive(views.SafetyView)
    """Status code, message, other active codes, latches, newest events."""

    def render(self) -> RenderableType:
        """Code line, then as many events as the panel's height allows."""
        size = self.content_size
        return views.render_safety(self.view, size.height or 6, size.width or 60)


class ScoreboardPanel(Panel):
    """``#scoreboard``: the session's trials in the paper's Table 6 layout."""

    TITLE = "scoreboard (Table 6)"
    VIEW = views.ScoreboardView

    view: reactive[views.ScoreboardView] = reactive(views.ScoreboardView)
    """Finished trials (ratio, trial, touch, boundary, time, best) and the running one."""

    def watch_view(self, view: views.ScoreboardView) -> None:
        """The title names what the ratio column holds (``ratio eps_a:eps_l``)."""
        self.border_title = f"scoreboard · {view.scale}" if view.scale != "ratio" else self.TITLE

    def render(self) -> RenderableType:
        """A table with the newest trials that fit (the best always kept)."""
        size = self.content_size
        return views.render_scoreboard(self.view, size.height or 8, legend=True,
                                       width=size.width or 80)


class StatusPanel(Panel):
    """``#status``: per-source rate, age, drops, link; tick p99, misses; recording."""

    TITLE = "status"
    VIEW = views.StatusView
    MIN_INTERVAL_S = 0.2

    view: reactive[views.StatusView] = reactive(views.StatusView)
    """Sources' health, engine timing and the recording file."""

    def render(self) -> RenderableType:
        """Source rows (red when bad), the engine line and the recording line."""
        size = self.content_size
        return views.render_status(self.view, size.width or 50,
                                   compact=self.has_class("-compact"))


class WorkspacePanel(Panel):
    """``#workspace``: top-down and side views of the table drawn in cells."""

    TITLE = "workspace"
    VIEW = views.WorkspaceView

    view: reactive[views.WorkspaceView | None] = reactive(None)
    """EEF, objects, goals and the operator's target (m, in B); None before a snapshot."""

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.extent = views.Extent()

    def render(self) -> RenderableType:
        """Both views at the panel's size (side by side when wide enough)."""
        size = self.content_size
        return views.render_workspace(self.view, self.extent, size.width or 40,
                                      size.height or 8)


class LogPanel(Widget):
    """``#log``: the session's log, newest last: session time, origin, the full message.

    The dashboard appends the new lines of each snapshot (``Snapshot.log``) to
    :attr:`lines`; the full-screen log (``l``) scrolls all of them.
    """

    lines: reactive[tuple[LogLine, ...]] = reactive(tuple)
    """Every log line of the session so far (the newest ``MAX_LINES``)."""

    MAX_LINES: ClassVar[int] = 5000

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.border_title = "log"
        self._offset = 0
        self._newest: LogLine | None = None  # the newest line of the last snapshot taken

    def take(self, log: tuple[LogLine, ...]) -> None:
        """Add the lines of ``log`` not seen yet; a line rewritten in place (same number)
        replaces its old text."""
        if not log or log[-1] == self._newest:  # nothing new (the usual snapshot)
            return
        self._newest = log[-1]
        lines = list(self.lines)
        for line in log:
            line = replace(line, seq=line.seq + self._offset)
            if not lines or line.seq > lines[-1].seq:
                lines.append(line)
                continue
            for i in range(len(lines) - 1, max(-1, len(lines) - 64), -1):
                if lines[i].seq == line.seq:
                    lines[i] = line
                    break
        self.lines = tuple(lines[-self.MAX_LINES:])

    def new_engine(self) -> None:
        """The next engine numbers its lines from 1 again: keep them after these."""
        self._offset = self.lines[-1].seq if self.lines else 0
        self._newest = None

    def render(self) -> RenderableType:
        """The newest lines that fit."""
        size = self.content_size
        return views.render_log(self.lines, size.width or 60, size.height or 8)


class Banner(Widget):
    """``#banner``: a fault stated in plain sight (engine died, profile switch failed)."""

    message: reactive[str] = reactive("")
    """The text shown; the banner is hidden while it is empty."""

    def render(self) -> RenderableType:
        """The message."""
        return self.message

    def watch_message(self, message: str) -> None:
        """Show the banner only when there is something to say."""
        self.display = bool(message)
