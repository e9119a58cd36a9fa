"""`teleop report`: the scoreboard matches the engine's own results; damaged files are
reported (1,000 random truncations and bit flips), never a crash; PNG figures."""

from __future__ import annotations

import argparse
import json
import random
from pathlib import Path

import pytest

from console import report
from console.cli import main as teleop
from console.engine import run_headless
from console.profiles import load_profile
from console.recording import Recorder


def _args(*files: Path, json_out: bool = True, plot: Path | None = None) -> argparse.Namespace:
    return argparse.Namespace(files=[str(f) for f in files], json=json_out,
                              plot=str(plot) if plot else None)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[Path, dict]]:
    d = tmp_path_factory.mktemp("rep")
    out = []
    for seed, speed in ((0, 0.1), (1, 0.2)):
        path = d / f"point{seed}.mcap"
        prof = load_profile("demo-point", overrides=[f"input.script.speed={speed}"])
        out.append((path, run_headless(prof, seed=seed, record=path)))
    short = d / "short.mcap"
    out.append((short, run_headless(load_profile("demo-point"), seed=3, record=short,
                                    duration_s=0.3)))
    return out


def test_scoreboard_matches_the_engine_results(recordings, capsys) -> None:
    files = [p for p, _ in recordings]
    assert report.run(_args(*files)) == 0
    out = json.loads(capsys.readouterr().out)
    assert [f["status"] for f in out["files"]] == ["complete"] * 3
    rows = out["scoreboard"]
    assert len(rows) == 3
    for row, (_, res) in zip(rows, recordings, strict=True):
        for key in ("success", "touch_violations", "boundary_violation", "total_time_s",
                    "max_force_n", "force_stops", "phases"):
            assert row[key] == res[key], key
        assert row["scale"] == res["scale"]
    done = [(r["total_time_s"], i) for i, r in enumerate(rows) if r["success"]]
    best = [i for i, r in enumerate(rows) if r["best"]]
    assert best == [min(done)[1]]  # the fastest clean successful trial
    assert out["files"][0]["session"]["profile"] == "demo-point"
    assert out["files"][0]["session"]["f_threshold_n"] == 40.0
    # the text form through the CLI: Table 6 columns, best marked
    assert teleop(["report", *map(str, files)]) == 0
    text = capsys.readouterr().out
    assert "ratio   trial  touch  boundary  time" in text
    assert text.count("*") == 1 and "phases reach" in text


def test_loop_stalls_are_counted_from_the_engines_events(tmp_path: Path, recordings,
                                                        capsys) -> None:
    """The engine's ``stall`` events (``/trial/events``) are counted; runs without any
    say 0."""
    path = tmp_path / "stalls.mcap"
    with Recorder(path, metadata={"profile_name": "demo-point"}) as rec:
        for k, call in enumerate(("backend.step", "input hand")):
            rec.log("/trial/events", 1_000_000 * (k + 1),
                    {"event": "stall", "call": call, "elapsed_ms": 27.4, "cpu_ms": 0.3})
        rec.log("/trial/events", 5_000_000, {"event": "operator", "command": "estop"})
    assert report.run(_args(path, recordings[0][0])) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    assert [f["streams"]["loop_stalls"] for f in files] == [2, 0]
    assert report.run(_args(path, json_out=False)) == 0
    assert "loop stalls 2" in capsys.readouterr().out


def test_missing_and_non_mcap_files_are_unreadable(tmp_path: Path, recordings, capsys) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all" * 10)
    assert report.run(_args(recordings[0][0], junk, tmp_path / "missing.mcap")) == 1
    out = json.loads(capsys.readouterr().out)
    assert [f["status"] for f in out["files"]] == ["complete", "unreadable", "unreadable"]
    assert "No such file" in out["files"][2]["damage"][0]
    assert len(out["scoreboard"]) == 1


def test_plots_are_written(tmp_path: Path, recordings, capsys) -> None:
    pytest.importorskip("matplotlib")
    assert report.run(_args(recordings[0][0], json_out=True, plot=tmp_path / "fig")) == 0
    figs = json.loads(capsys.readouterr().out)["figures"]
    assert len(figs) == 3
    for f in figs:
        data = Path(f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_truncations_and_bit_flips_are_reported_never_crash(tmp_path: Path, recordings,
                                                             capsys) -> None:
    src, res = recordings[2]
    data = src.read_bytes()
    assert report.run(_args(src)) == 0
    clean = json.loads(capsys.readouterr().out)["files"][0]
    rnd = random.Random(11)
    target = tmp_path / "damaged.mcap"
    statuses: dict[str, int] = {}
    for i in range(1000):
        buf = bytearray(data)
        if i % 3 != 1:
            del buf[rnd.randrange(len(buf)):]
        if i % 3 != 0 and buf:
            for _ in range(rnd.choice((1, 1, 3))):
                j = rnd.randrange(len(buf))
                buf[j] ^= 1 << rnd.randrange(8)
        target.write_bytes(bytes(buf))
        code = report.run(_args(target))
        out = json.loads(capsys.readouterr().out)["files"][0]
        statuses[out["status"]] = statuses.get(out["status"], 0) + 1
        assert code in (0, 1)
        if bytes(buf) != data:  # any change is noticed and said
            assert out["status"] != "complete" and out["damage"], i
        if i % 3 == 0:  # truncated only: what is reported is the original's or absent
            assert out["trials"] in ([], clean["trials"])
            assert out["session"] in ({}, clean["session"]) or out["session"]["messages"] <= \
                clean["session"]["messages"]
    assert statuses.get("incomplete", 0) > 300 and statuses.get("damaged", 0) > 100
    print(statuses)
    assert res["recording_error"] == ""
