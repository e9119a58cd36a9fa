"""Dashboard panels: each shows one immutable view set from above (attributes down)."""

from __future__ import annotations

from console.app.widgets.panels import (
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

__all__ = [
    "Banner", "ForcesPanel", "GesturePanel", "LogPanel", "ModePanel", "Panel", "SafetyPanel",
    "ScalesPanel", "ScoreboardPanel", "StatusPanel", "WorkspacePanel",
]
