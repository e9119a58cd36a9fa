"""``teleop study --executor ray`` on a local Ray (2 CPUs): the rows of ``--jobs 2``, resume,
and a worker killed mid-trial (a real SIGKILL of the Ray worker) as one retried trial."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import pytest

from console.study import ProcessExecutor, RayExecutor, TrialSpec
from console.study import run as study_run

ray = pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[1]
KILLER = '''
import os, signal
from pathlib import Path
from console import hookimpl
from teleop_basic.tasks import FreeTask

class KilledOnce(FreeTask):
    """free, whose first run SIGKILLs its own process (the Ray worker) mid-trial."""
    name = "killed-once"
    description = "free; the first run kills its worker"
    calls = 0

    def update(self, state, safety, events):
        KilledOnce.calls += 1
        mark = Path(__file__).with_suffix(".killed")
        if KilledOnce.calls == 200 and not mark.exists():
            mark.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return super().update(state, safety, events)

@hookimpl
def register_tasks(register):
    register(KilledOnce)
'''
COLUMNS = ("ratio", "overrides", "seed", "trial", "success", "touch", "boundary", "time",
           "time_s", "max_force_n", "time_over_threshold_s", "force_stops", "best", "error")


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray of 2 CPUs; workers import this tree (PYTHONPATH)."""
    path = os.pathsep.join([str(ROOT), str(ROOT / "plugins"), os.environ.get("PYTHONPATH", "")])
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = path
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": path}})
    try:
        yield
    finally:
        ray.shutdown()
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old


class Counting:
    def __init__(self, inner) -> None:
        self.inner, self.ran = inner, []

    def run(self, specs: list[TrialSpec]):
        self.ran += [s.path for s in specs]
        yield from self.inner.run(specs)


def _args(out: Path, **kw) -> argparse.Namespace:
    base = dict(profile="demo-point", task=None, grid="mapper.scale=1,2", seeds=2, jobs=1,
                out=str(out), json=True, plugins_dir=None, executor="ray", address=None)
    return argparse.Namespace(**{**base, **kw})


def _summary_rows(out: str) -> list[dict]:
    """The summary's rows (Ray's raylet may print a line of its own before it)."""
    return json.loads(next(line for line in out.splitlines() if line.startswith("{")))["rows"]


def _rows(capsys) -> list[dict]:
    return _summary_rows(capsys.readouterr().out)


@pytest.fixture(scope="module")
def by_jobs(tmp_path_factory: pytest.TempPathFactory) -> list[dict]:
    """The ``--jobs 2`` rows, before Ray starts (its start-up would load the machine)."""
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = study_run(_args(tmp_path_factory.mktemp("jobs"), executor="local", jobs=2),
                         executor=ProcessExecutor(2))
    assert code == 0
    return _summary_rows(buf.getvalue())


@pytest.mark.slow  # ≈ 40 s here: two studies and a resume
def test_ray_gives_the_rows_of_jobs_2_and_a_resumed_study_skips_finished_trials(
        by_jobs, local_ray, tmp_path: Path, capsys) -> None:
    ex = Counting(RayExecutor())
    assert study_run(_args(tmp_path / "ray"), executor=ex) == 0
    by_ray = _rows(capsys)
    assert len(ex.ran) == 4
    assert [{k: r[k] for k in COLUMNS} for r in by_ray] == [
        {k: r[k] for k in COLUMNS} for r in by_jobs]
    assert all(r["success"] is True and not r["retried"] for r in by_ray)
    Path(by_ray[3]["recording"]).unlink()  # lost: only it runs again
    again = Counting(RayExecutor())
    assert study_run(_args(tmp_path / "ray"), executor=again) == 0
    assert again.ran == [by_ray[3]["recording"]]
    assert [{k: r[k] for k in COLUMNS} for r in _rows(capsys)] == [
        {k: r[k] for k in COLUMNS} for r in by_ray]


def test_a_worker_killed_mid_trial_is_one_retried_trial(local_ray, tmp_path: Path,
                                                        capsys) -> None:
    plugins = tmp_path / "plugins"
    plugins.mkdir()
    (plugins / "killer.py").write_text(KILLER)
    args = _args(tmp_path / "study", task="killed-once", grid="engine.max_trial_s=1", seeds=2,
                 plugins_dir=str(plugins))
    code = study_run(args)  # through the CLI's own choice of executor
    captured = capsys.readouterr()
    assert code == 0, captured
    rows = _summary_rows(captured.out)
    killed = int((plugins / "killer.killed").read_text())
    assert killed != os.getpid()  # a worker died, not this process
    retried = [r for r in rows if r["retried"]]
    assert len(retried) == 1 and retried[0]["error"] == "" and "worker lost" in retried[0][
        "retried"], rows
    assert all(r["error"] == "" for r in rows)
    assert "(retried: worker lost)" in captured.err  # the progress line names it


def test_address_needs_the_ray_executor(tmp_path: Path) -> None:
    from console.errors import UsageError

    with pytest.raises(UsageError, match="--address needs --executor ray"):
        study_run(_args(tmp_path / "x", executor="local", address="auto"))
