"""Packaging: the core runs on its own dependencies; a plugin whose extra is missing says
which extra to install; the package ships its type information."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXTRA_ONLY = ("mujoco", "pinocchio", "sklearn", "threadpoolctl", "pylsl", "websockets")
"""Modules that only an extra installs: the core never imports them."""

_BLOCK = '''
import importlib.abc, sys

class _NotInstalled(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {blocked!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None

sys.meta_path.insert(0, _NotInstalled())
'''


def _python(code: str, *, blocked: tuple[str, ...] = (), tmp: Path | None = None,
            timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter; ``blocked`` top-level modules are not installed
    there (nor in the processes it starts: a ``sitecustomize`` on the path hides them)."""
    env = dict(os.environ)
    if blocked:
        assert tmp is not None
        (tmp / "sitecustomize.py").write_text(_BLOCK.format(blocked=tuple(blocked)))
        env["PYTHONPATH"] = os.pathsep.join([str(tmp), env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=ROOT)


def test_core_commands_and_exports_import_no_extra():
    code = (
        "import contextlib, io, sys\n"
        "import console\n"
        "from console.cli import main\n"
        "for argv in (['--help'], ['plugins'], ['plugins', '--json']):\n"
        "    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "        main(argv)\n"
        "for name in console.__all__:\n"
        "    getattr(console, name)\n"
        f"print(sorted(m for m in sys.modules if m.split('.')[0] in {EXTRA_ONLY!r}))")
    run = _python(code)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().splitlines()[-1] == "[]", run.stdout


def test_plugins_list_without_any_extra(tmp_path):
    run = _python("import sys; from console.cli import main; sys.exit(main(['plugins']))",
                  blocked=EXTRA_ONLY, tmp=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "mujoco" in run.stdout and "Traceback" not in run.stderr


def test_missing_mujoco_extra_is_one_line_naming_the_extra(tmp_path):
    run = _python("import sys; from console.cli import main; sys.exit(main(["
                  "'run', '--headless', '--profile', 'profiles/demo-mujoco.toml', "
                  "'--duration', '0.2']))", blocked=("mujoco",), tmp=tmp_path)
    assert run.returncode != 0
    assert "Traceback" not in run.stderr, run.stderr
    assert "pip install 'teleop-console[mujoco]'" in run.stderr, run.stderr
    assert run.stderr.strip().splitlines() == [
        "teleop: mujoco is not installed: pip install 'teleop-console[mujoco]'"], run.stderr


def test_require_names_the_missing_module_and_the_install_line(tmp_path):
    run = _python("from console import PluginError, require\n"
                  "try:\n    require('sklearn.mixture', 'teleop-console[leap]')\n"
                  "except PluginError as exc:\n    print(exc)\n",
                  blocked=("sklearn",), tmp=tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == ("sklearn is not installed (needed for sklearn.mixture): "
                                  "pip install 'teleop-console[leap]'")


def test_extras_declare_every_first_party_plugin_library():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = meta["optional-dependencies"]

    def names(reqs: list[str]) -> set[str]:
        return {r.split(">")[0].split("=")[0].split("[")[0].strip() for r in reqs}

    core = names(meta["dependencies"])
    assert {"mujoco", "pin", "scikit-learn", "pylsl", "websockets"}.isdisjoint(core)
    assert {"zstandard", "lz4", "mcap", "orjson", "numpy", "scipy"} <= core
    assert names(extras["mujoco"]) == {"mujoco", "pin"}
    assert {"scikit-learn", "websockets"} <= names(extras["leap"])
    assert names(extras["imu"]) == {"pylsl"}
    assert "ur-rtde" not in core
    assert names(extras["ur"]) == {"ur-rtde", "teleop-console"}  # the simulator's arm: mujoco
    assert "mypy" in names(extras["test"])
    assert names(extras["foxglove"]) == {"foxglove-sdk"} and names(extras["ray"]) == {"ray"}
    assert extras["all"] == ["teleop-console[mujoco,leap,imu,ur,plot,foxglove,ray]"]


def test_console_ships_py_typed():
    assert (ROOT / "console" / "py.typed").is_file()
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "py.typed" in data["package-data"]["console"]
