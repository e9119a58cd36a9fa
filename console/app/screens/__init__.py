"""Screens: the dashboard, typed modals (confirm, profile list), the profile-errors screen,
the help screen and the full-screen log."""

from __future__ import annotations

from console.app.screens.confirm import ConfirmScreen
from console.app.screens.dashboard import Dashboard
from console.app.screens.help import HelpScreen, LogScreen
from console.app.screens.profile_errors import ProfileErrorsScreen
from console.app.screens.profiles import ProfileListScreen

__all__ = ["ConfirmScreen", "Dashboard", "HelpScreen", "LogScreen", "ProfileErrorsScreen",
           "ProfileListScreen"]
