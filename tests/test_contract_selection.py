"""A third party's CI runs the contract suites over its own plugins only (pytester)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

pytest_plugins = ("pytester",)

ROOT = Path(__file__).resolve().parent.parent

PACKAGE = '''
from console import Feedback, FeedbackSink, hookimpl


class Buzz(FeedbackSink):
    name = "buzz"
    description = "renders 200 Hz on every axis"

    def feed(self, force, torque, safety):
        return Feedback(vibration_hz=(200.0, 200.0, 200.0))


@hookimpl
def register_feedback_sinks(register):
    register(Buzz)
'''

DEVICE = '''
from pathlib import Path

from console import InputSource, SourceHealth, hookimpl


class Tripwire(InputSource):
    """An installed device source: opening it leaves a mark."""

    name = "tripwire"
    description = "an installed source another author's CI must not open"

    def open(self):
        Path(__file__).with_name("OPENED").write_text("opened")

    def read(self, now_ns):
        return None

    def health(self, now_ns):
        return SourceHealth(self.context.role)


@hookimpl
def register_input_sources(register):
    register(Tripwire)
'''

TESTS = '''
import pytest
from console.testing import check_feedback, check_input_source, check_mapper


def test_feedback_contract(feedback_plugin):
    check_feedback(feedback_plugin)


def test_input_contract(input_plugin):
    check_input_source(input_plugin)


def test_mapper_contract(mapper_plugin):
    check_mapper(mapper_plugin)


@pytest.mark.teleop_plugins("passthrough")
def test_marked(mapper_plugin):
    assert mapper_plugin.name == "passthrough"
'''


@pytest.fixture
def installed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The author's package and another's device package, installed (dist-infos with a
    ``teleop`` entry point each)."""
    site = tmp_path / "site"
    for dist, ep, module, source in (("teleop_buzz", "buzzpkg", "teleop_buzz", PACKAGE),
                                     ("teleop_device", "device", "teleop_device", DEVICE)):
        info = site / f"{dist}-0.1.dist-info"
        info.mkdir(parents=True)
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
        (info / "entry_points.txt").write_text(f"[teleop]\n{ep} = {module}\n")
        (site / f"{module}.py").write_text(source)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(site), str(ROOT),
                                                      str(ROOT / "plugins")]))
    return site


def test_teleop_plugins_limits_the_contract_fixtures(pytester: pytest.Pytester, installed: Path):
    pytester.makepyfile(test_mine=TESTS)
    result = pytester.runpytest_subprocess("--teleop-plugins", "buzzpkg", "-v", "-p",
                                           "no:cacheprovider")
    # buzz only: no source, no mapper of the author's; the marker narrows further
    result.assert_outcomes(passed=1, skipped=3)
    result.stdout.fnmatch_lines(["*test_feedback_contract?buzz? PASSED*"])
    # the mapper suite took samples from the selected sources only: no other was opened
    assert not (installed / "OPENED").exists()
    # by name, across packages: one sink of the author's and a first-party mapper
    result = pytester.runpytest_subprocess("--teleop-plugins", "buzz,passthrough", "-v")
    result.assert_outcomes(passed=3, skipped=1)
    result.stdout.fnmatch_lines(["*test_mapper_contract?passthrough? PASSED*"])


def test_without_a_selection_every_installed_plugin_is_checked(pytester: pytest.Pytester,
                                                               installed: Path):
    pytester.makepyfile(test_mine='''
from console.testing import check_input_source


def test_input_contract(input_plugin):
    check_input_source(input_plugin)
''')
    result = pytester.runpytest_subprocess("-v", "-k", "tripwire")
    result.assert_outcomes(passed=1)
    assert (installed / "OPENED").exists()
