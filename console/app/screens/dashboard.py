"""The one dashboard screen: nine panels, a fault banner and the key footer.

Three layouts by terminal size: *narrow* (below 100×30, down to the 80×24 minimum: the
gesture and scales panels are one line each, the log or the workspace shares one slot),
*compact* (100×30) and *wide* (≥ 140 columns: the workspace and the log both shown).
Below 80×24 the screen says the minimum size instead.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.events import Resize
from textual.geometry import Size
from textual.reactive import var
from textual.screen import Screen
from textual.widgets import Footer, Static

from console.app.widgets import (
    Banner,
    ForcesPanel,
    GesturePanel,
    LogPanel,
    ModePanel,
    Panel,
    SafetyPanel,
    ScalesPanel,
    ScoreboardPanel,
    StatusPanel,
    WorkspacePanel,
)
from console.types import Snapshot

WIDE_COLUMNS = 140
"""At this terminal width and above the dashboard switches to its wide layout."""
COMPACT_SIZE = (100, 30)
"""Below this width or height the dashboard uses its narrow layout."""
MIN_SIZE = (80, 24)
"""The smallest terminal the dashboard fits; below it the screen says so."""


def layout_for(size: Size) -> str:
    """``"small"`` (below ``MIN_SIZE``), ``"narrow"``, ``"compact"`` or ``"wide"``."""
    if size.width < MIN_SIZE[0] or size.height < MIN_SIZE[1]:
        return "small"
    if size.width < COMPACT_SIZE[0] or size.height < COMPACT_SIZE[1]:
        return "narrow"
    return "wide" if size.width >= WIDE_COLUMNS else "compact"


class Dashboard(Screen[None]):
    """Left column: mode, gesture, scales, forces, safety. Right: workspace or log, status,
    scores.

    :attr:`snapshot` is set by the app for every new engine snapshot (attributes down); the
    screen hands each panel its own view, so only panels whose view changed repaint.
    """

    snapshot: var[Snapshot | None] = var(None, init=False)
    """The newest engine snapshot shown (None before the engine's first). A ``var``: setting
    it repaints only the panels whose view changed, never the whole screen."""

    engine: var[str] = var("starting")
    """``"starting"``, ``"running"`` or ``"died"``; shown by ``#mode``."""

    switching: var[str] = var("")
    """The profile a switch is starting ("" when none); shown by ``#mode``."""

    show_log: var[bool | None] = var(None)
    """The shared slot shows the log (True) or the workspace (False); None: the layout's
    default (the log when narrow)."""

    layout_name: var[str] = var("compact")
    """The current layout (``layout_for``)."""

    def compose(self) -> ComposeResult:
        """Banner on top, two columns, footer."""
        yield Banner(id="banner")
        yield Static("", id="too-small")
        with Horizontal(id="columns"):
            with Vertical(id="left"):
                yield ModePanel(id="mode")
                yield GesturePanel(id="gesture")
                yield ScalesPanel(id="scales")
                yield ForcesPanel(id="forces")
                yield SafetyPanel(id="safety")
            with Vertical(id="right"):
                yield WorkspacePanel(id="workspace")
                yield LogPanel(id="log")
                yield StatusPanel(id="status")
                yield ScoreboardPanel(id="scoreboard")
        yield Footer()

    def on_mount(self) -> None:
        """Pick the layout for the current size; show the engine state."""
        self._relayout(self.app.size)
        self.query_one(ModePanel).engine = self.engine

    def on_resize(self, event: Resize) -> None:
        """Switch layouts with the terminal's size."""
        self._relayout(event.size)

    def _relayout(self, size: Size) -> None:
        self.layout_name = name = layout_for(size)
        for layout in ("small", "narrow", "compact", "wide"):
            self.set_class(name == layout, f"-{layout}")
        self.query_one(StatusPanel).set_class(name == "narrow", "-compact")
        footer = self.query_one(Footer)
        footer.compact = name in ("narrow", "small")
        footer.show_command_palette = name not in ("narrow", "small")  # ctrl+p: in the help
        self.query_one("#too-small", Static).update(
            f"This terminal is {size.width}×{size.height}; the console needs at least "
            f"{MIN_SIZE[0]}×{MIN_SIZE[1]}. Enlarge it (space still e-stops, q quits).")
        self._show_slot()

    def watch_show_log(self) -> None:
        self._show_slot()

    def _show_slot(self) -> None:
        """The workspace and the log share one slot except in the wide layout."""
        if not self.is_mounted:
            return
        wide = self.layout_name == "wide"
        log = self.show_log if self.show_log is not None else self.layout_name == "narrow"
        self.query_one(WorkspacePanel).display = wide or not log
        self.query_one(LogPanel).display = wide or log

    def toggle_slot(self) -> None:
        """Swap the workspace and the log in their shared slot."""
        shown = self.query_one(LogPanel).display
        self.show_log = not shown

    def watch_snapshot(self, snapshot: Snapshot | None) -> None:
        """Hand each panel its view of the new snapshot, and the log its new lines."""
        if snapshot is None:
            return
        for panel in self.query(Panel):
            panel.show(snapshot)
        for log in self.query(LogPanel):  # none before the screen is composed
            log.take(snapshot.log)

    def watch_engine(self, engine: str) -> None:
        """Pass the engine state to the mode panel; on a death show the last snapshot fully."""
        if not self.is_mounted:
            return
        self.query_one(ModePanel).engine = engine
        if engine == "died" and self.snapshot is not None:
            for panel in self.query(Panel):
                panel.show(self.snapshot, force=True)

    def watch_switching(self, profile: str) -> None:
        if self.is_mounted:
            self.query_one(ModePanel).switching = profile

    def set_banner(self, message: str) -> None:
        """Show ``message`` in the fault banner ("" hides it)."""
        self.query_one(Banner).message = message
