"""The profile-switch list as a typed modal: dismisses with the chosen path or None."""

from __future__ import annotations

from pathlib import Path

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Footer, Label, OptionList
from textual.widgets.option_list import Option


class ProfileListScreen(ModalScreen["Path | None"]):
    """Pick one of ``profiles`` (``(name, path)`` pairs); ``escape`` cancels (None)."""

    BINDINGS = [Binding("escape", "cancel", "Cancel", id="profiles_cancel"),
                Binding("enter", "pick", "Pick", id="profiles_pick", show=True)]

    def __init__(self, profiles: list[tuple[str, Path]], current: str = "") -> None:
        super().__init__(classes="profiles")
        self.profiles = [(name, Path(path)) for name, path in profiles]
        self.current = current

    def compose(self) -> ComposeResult:
        """A title and one option per profile (the current one marked)."""
        with Vertical(id="dialog"):
            yield Label("Switch profile (Enter picks, Esc cancels)", id="question")
            if not self.profiles:
                yield Label("no profiles found", id="empty")
            options = [Option(f"{'● ' if name == self.current else '  '}{name}   {path}",
                              id=str(i)) for i, (name, path) in enumerate(self.profiles)]
            yield OptionList(*options, id="profile-list")
        yield Footer()

    def on_mount(self) -> None:
        """Focus the list on the current profile."""
        option_list = self.query_one(OptionList)
        option_list.focus()
        for i, (name, _) in enumerate(self.profiles):
            if name == self.current:
                option_list.highlighted = i

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        """Enter on a profile picks it."""
        event.stop()
        self.dismiss(self.profiles[int(event.option.id or 0)][1])

    def action_cancel(self) -> None:
        """Keep the current profile."""
        self.dismiss(None)

    def action_pick(self) -> None:
        """Pick the highlighted profile."""
        highlighted = self.query_one(OptionList).highlighted
        if highlighted is not None and self.profiles:
            self.dismiss(self.profiles[highlighted][1])
