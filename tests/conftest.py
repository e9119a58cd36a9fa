"""Suite-wide fixtures: every test runs with its own operator directory; tests marked
``sysfs`` (they write this machine's /sys PM QoS files) run only with TELEOP_TEST_SYSFS=1."""

from __future__ import annotations

import os

import pytest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip the ``sysfs`` tests unless the machine's owner opted in."""
    if os.environ.get("TELEOP_TEST_SYSFS") == "1":
        return
    skip = pytest.mark.skip(reason="writes /sys/devices/system/cpu/*/power/"
                            "pm_qos_resume_latency_us; set TELEOP_TEST_SYSFS=1 to run")
    for item in items:
        if item.get_closest_marker("sysfs"):
            item.add_marker(skip)


@pytest.fixture(autouse=True)
def _user_dir(teleop_user_dir):
    """Point TELEOP_USER_DIR at a temporary folder for every test (console.testing)."""
    return teleop_user_dir
