"""The help screen (``?``) and the full-screen log (``l``)."""

from __future__ import annotations

from typing import Any

from rich.table import Table
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Footer, RichLog, Static

from console.app import views

MARKS = (
    ("mode", "the FSM state; a latched stop (ESTOP, FORCE_STOP, PLUGIN_FAULT) shows it "
             "held, in grey, beside the red latch"),
    ("safety", "the governor's code and its full reason; r recovers a latch"),
    ("force", "Fx Fy Fz |F| in the robot base B (N): ╎ gate (vibration starts), ┃ stop "
              "(FORCE_STOP), ▌ the highest of the last 2 s"),
    ("scoreboard", "Table 6: the trial's scale (ratio ε_l:ε_a for a ratio mapper), trial "
                   "per scale, touch violations, boundary In/Out, time mm:ss or stopped "
                   f"(ended before the task was done); {views.SCORE_LEGEND}"),
    ("workspace", "top view x→ y↑ and side view x→ z↑ of B: ◆ TCP, ● object, ○ goal, "
                  "× the operator's target"),
    ("log", "session time m:ss.s, origin (key, gesture, governor, engine, device, "
            "recording), the full message"),
)
"""What the dashboard's panels, columns and marks mean."""


class HelpScreen(ModalScreen[None]):
    """Every key of the active profile (remapped keys included) and the panels' marks.
    A modal: only its own keys (and e-stop) act and show in its footer."""

    BINDINGS = [Binding("escape,question_mark,q", "close", "close", id="help_close")]

    def __init__(self, keys: list[tuple[str, str, str]]) -> None:
        super().__init__(classes="help")
        self.keys = keys

    def compose(self) -> ComposeResult:
        """The key table and the marks, scrollable."""
        table = Table(box=None, padding=(0, 1), show_header=True, header_style="bold dim",
                      expand=True)
        table.add_column("key", no_wrap=True, style="bold cyan")
        table.add_column("does", ratio=1)
        section = ""
        for sec, key, what in self.keys:
            if sec != section:
                section = sec
                table.add_row("", Text(sec, style="bold underline"))
            table.add_row(key, what)
        marks = Table(box=None, padding=(0, 1), show_header=False, expand=True)
        marks.add_column("panel", no_wrap=True, style="bold")
        marks.add_column("shows", ratio=1)
        for name, what in MARKS:
            marks.add_row(name, what)
        with VerticalScroll(id="help-body") as body:
            body.border_title = "help: keys of this profile (Esc closes)"
            yield Static(table, id="help-keys")
            yield Static(Text("\npanels and marks", style="bold underline"))
            yield Static(marks, id="help-marks")
        yield Footer()

    def action_close(self) -> None:
        """Back to the dashboard."""
        self.dismiss(None)


class LogScreen(ModalScreen[None]):
    """The session's log in full, scrollable; new lines keep coming while it is open.
    A modal: only its own keys (and e-stop) act and show in its footer."""

    BINDINGS = [Binding("escape,l,q", "close", "close", id="log_close"),
                Binding("home", "top", "top", id="log_top"),
                Binding("end", "bottom", "newest", id="log_bottom")]

    def __init__(self, panel: Any) -> None:
        super().__init__(classes="log")
        self.panel = panel
        self._shown = 0

    def compose(self) -> ComposeResult:
        """The log and the footer."""
        log = RichLog(wrap=True, id="log-body", auto_scroll=True)
        log.border_title = "log (↑ ↓ PgUp PgDn scroll, End: newest, Esc closes)"
        yield log
        yield Footer()

    def on_mount(self) -> None:
        """Write what there is; follow new lines."""
        self.query_one(RichLog).focus()
        self.follow()
        self.set_interval(0.2, self.follow)

    def follow(self) -> None:
        """Write the lines added since the last call."""
        lines = self.panel.lines
        log = self.query_one(RichLog)
        if not lines:
            if not self._shown:
                log.write(Text("no events yet", style="dim"))
                self._shown = -1
            return
        last = self._shown
        for line in lines:
            if line.seq > last:
                log.write(views.log_text(line))
                self._shown = line.seq

    def action_top(self) -> None:
        self.query_one(RichLog).scroll_home()

    def action_bottom(self) -> None:
        self.query_one(RichLog).scroll_end()

    def action_close(self) -> None:
        """Back to the dashboard."""
        self.dismiss(None)
