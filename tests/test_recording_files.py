"""Recording files as a user's faults make them (issue 17 items 6-7, issue 21): the pipe
framing, the streaming reader's memory, safe creation (no overwrite, no symlink, no stray
folders, 0600/0700), a full disk in a headless run, and the reader's FIFO, symlink loop,
two joined recordings and a chunk cut out of a file."""

from __future__ import annotations

import base64
import json
import os
import stat
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import pytest

from console.cli import main as teleop
from console.errors import RecordingError
from console.framing import HEADER, FrameReader, FrameWriter
from console.recording import Recorder, open_reader

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{ROOT / 'plugins'}"}
META = {"profile": "[operator]\nname = 'files-test'\n"}


def _record(path: Path, bursts: int = 1, **kw) -> Path:
    """A small complete recording: ``bursts`` chunks of 50 trial events each."""
    with Recorder(path, metadata=META, **kw) as rec:
        for b in range(bursts):
            for i in range(50):
                rec.log("/trial/events", (b * 50 + i) * 1_000_000, {"event": "e", "i": i})
            assert rec.sync() == ""  # one chunk per burst
    return path


# ------------------------------------------------------------------------- framing


def test_frames_cross_a_full_pipe_whole_and_in_order() -> None:
    r, w = os.pipe()
    out, inp = FrameWriter(w), FrameReader(r, poll_s=0.001)
    sent = [((i, "x" * i, [1.5, None]), bytes([i % 256]) * (i * 997)) for i in range(120)]
    got, weights = [], 0
    for value, data in sent:
        out.put(value, data, weight=2)
    with pytest.raises(BlockingIOError):  # 7 MB into a 64 kB pipe no one reads yet
        while out.pending:
            weights += out.write()
    while out.pending or len(got) < len(sent):
        try:
            weights += out.write() if out.pending else 0
        except BlockingIOError:
            pass  # the pipe is full again: the reader takes frames out
        while (frame := inp.next(0.0)) is not None:
            got.append((frame[0], bytes(frame[1])))
    assert got == sent and weights == 2 * len(sent)
    os.close(w)
    assert inp.next(0.1) is None and inp.eof
    os.close(r)


def test_a_partial_frame_at_the_end_is_dropped_and_a_gone_reader_is_an_error() -> None:
    r, w = os.pipe()
    os.write(w, HEADER.pack(100, 0) + b"\x00" * 10)  # a writer killed mid-frame
    os.close(w)
    inp = FrameReader(r, poll_s=None)  # waits in select
    assert inp.next(1.0) is None and inp.eof
    os.close(r)
    r, w = os.pipe()
    os.close(r)
    out = FrameWriter(w)
    out.put(("E",))
    with pytest.raises(BrokenPipeError):
        out.write()
    os.close(w)


def test_a_select_reader_times_out_without_input() -> None:
    r, w = os.pipe()
    t0 = time.monotonic()
    assert FrameReader(r, poll_s=None).next(0.2) is None
    assert time.monotonic() - t0 >= 0.19
    os.close(r)
    os.close(w)


# -------------------------------------------------------------- streaming reader


def test_the_reader_streams_a_large_file_with_bounded_memory(tmp_path: Path) -> None:
    """A 64 MiB recording is read (every message decoded) with a traced peak of a
    fraction of its size: chunk by chunk, never the whole file."""
    from mcap.writer import CompressionType, Writer

    path = tmp_path / "large.mcap"
    n = 16_000
    blob = base64.b64encode(os.urandom(3000)).decode()  # 4 kB of JSON per message
    with path.open("wb") as f:
        w = Writer(f, chunk_size=1 << 20, compression=CompressionType.NONE)
        w.start(profile="", library="test")
        sid = w.register_schema("s", "jsonschema", b"{}")
        cid = w.register_channel("/trial/events", "json", sid)
        for i in range(n):
            w.add_message(cid, i, json.dumps({"i": i, "x": blob}).encode(), i)
        w.finish()
    size = path.stat().st_size
    assert size > 60 << 20
    tracemalloc.start()
    try:
        rec = open_reader(path)
        seen = sum(1 for _ in rec.messages())
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert rec.closed and rec.counts == {"/trial/events": n} and seen == n
    assert peak < size / 4, (peak, size)


# --------------------------------------------------------------- safe creation


def test_an_existing_file_is_refused_unless_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(b"keep")
    with pytest.raises(RecordingError, match=r"x\.mcap: it exists \(give --overwrite"):
        Recorder(path, metadata=META)
    assert path.read_bytes() == b"keep"
    path.chmod(0o644)
    _record(path, overwrite=True)
    assert open_reader(path).complete
    assert stat.S_IMODE(path.stat().st_mode) == 0o600  # the replaced file's mode is not kept


def test_a_symlink_is_refused_and_its_target_untouched(tmp_path: Path) -> None:
    target = tmp_path / "precious.txt"
    target.write_text("precious")
    target.chmod(0o644)
    link = tmp_path / "link.mcap"
    link.symlink_to(target)
    dangling = tmp_path / "dangling.mcap"
    dangling.symlink_to(tmp_path / "nothing-here")
    for path in (link, dangling):
        for overwrite in (False, True):
            with pytest.raises(RecordingError, match="it is a symbolic link"):
                Recorder(path, metadata=META, overwrite=overwrite)
    assert target.read_text() == "precious" and stat.S_IMODE(target.stat().st_mode) == 0o644
    assert not (tmp_path / "nothing-here").exists()


def test_modes_are_0600_and_0700_whatever_the_umask(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("TELEOP_USER_DIR", str(tmp_path / "user"))
    from console.profiles import recordings_dir

    path = recordings_dir() / "a" / "b" / "x.mcap"
    old = os.umask(0)
    try:
        _record(path)
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    for d in (tmp_path / "user", recordings_dir(), path.parent.parent, path.parent):
        assert stat.S_IMODE(d.stat().st_mode) == 0o700, d


def test_no_folder_is_made_outside_the_user_data_dir(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("TELEOP_USER_DIR", str(tmp_path / "user"))
    path = tmp_path / "nope" / "deeper" / "x.mcap"
    with pytest.raises(RecordingError, match=r"folder .*nope/deeper does not exist"):
        Recorder(path, metadata=META)
    assert not (tmp_path / "nope").exists()


def test_teleop_run_record_refuses_and_overwrites_as_asked(tmp_path: Path, capsys) -> None:
    path = tmp_path / "run.mcap"
    path.write_bytes(b"old")
    target = tmp_path / "target.txt"
    target.write_text("untouched")
    (tmp_path / "link.mcap").symlink_to(target)
    base = ["run", "--profile", "demo-point", "--json", "--record"]
    for rec, why in ((path, "it exists (give --overwrite"),
                     (tmp_path / "link.mcap", "it is a symbolic link"),
                     (tmp_path / "missing" / "x.mcap", "does not exist")):
        assert teleop([*base, str(rec)]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and why in err[0] and str(rec) in err[0], err
    assert path.read_bytes() == b"old" and target.read_text() == "untouched"
    assert not (tmp_path / "missing").exists()
    assert teleop([*base, str(path), "--overwrite"]) == 0
    assert json.loads(capsys.readouterr().out)["success"] is True
    assert open_reader(path).complete


def test_replay_refuses_an_existing_output_unless_overwrite(tmp_path: Path, capsys) -> None:
    src = tmp_path / "src.mcap"
    assert teleop(["run", "--profile", "demo-point", "--json", "--record", str(src)]) == 0
    capsys.readouterr()
    out = tmp_path / "src.replay.mcap"
    assert teleop(["replay", str(src), "--json"]) == 0 and open_reader(out).complete
    capsys.readouterr()
    before = out.read_bytes()
    assert teleop(["replay", str(src), "--json"]) == 1
    assert "it exists (give --overwrite" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert teleop(["replay", str(src), "--json", "--overwrite"]) == 0
    assert json.loads(capsys.readouterr().out)["same"] is True


# ------------------------------------------------------------------ a full disk


@pytest.fixture
def full_disk(tmp_path: Path):
    """A 64 kB tmpfs: a real full file system (needs root to mount)."""
    d = tmp_path / "full"
    d.mkdir()
    out = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(d)],
                         capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs: {out.stderr.strip() or out.returncode}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)


def test_disk_full_in_a_headless_run_latches_and_is_no_success(full_disk: Path,
                                                               tmp_path: Path) -> None:
    from console.engine import run_headless
    from console.profiles import load_profile

    ok = run_headless(load_profile("demo-point"), seed=0, record=tmp_path / "ok.mcap")
    assert ok["success"] is True and ok["latched"] == [] and ok["recording_error"] == ""
    rep = run_headless(load_profile("demo-point"), seed=0, record=full_disk / "x.mcap")
    assert "No space left on device" in rep["recording_error"], rep
    assert rep["latched"] == ["PLUGIN_FAULT"] and rep["success"] is not True, rep
    rec = open_reader(full_disk / "x.mcap")
    assert not rec.complete and rec.session  # the header made it: readable, incomplete


# ---------------------------------------------------------------------- reading


def test_report_on_a_fifo_is_one_line_and_exit_2(tmp_path: Path) -> None:
    fifo = tmp_path / "rec.mcap"
    os.mkfifo(fifo)
    out = subprocess.run([sys.executable, "-m", "console.cli", "report", str(fifo)],
                         capture_output=True, text=True, timeout=60, env=ENV)
    assert out.returncode == 2, out
    assert out.stderr.strip() == f"teleop report: {fifo}: not a regular file (a FIFO)"
    with pytest.raises(RecordingError, match="not a regular file"):
        open_reader(fifo)  # (no writer: it would wait for ever if it opened it blocking)


def test_a_device_is_named_alike_by_the_report_the_reader_and_the_profile_loader() -> None:
    """One check for every file a user names: ``/dev/null`` is "a device" to all three."""
    from console.errors import ProfileError
    from console.profiles import load_profile

    out = subprocess.run([sys.executable, "-m", "console.cli", "report", os.devnull],
                         capture_output=True, text=True, timeout=60, env=ENV)
    assert out.returncode == 2, out
    assert out.stderr.strip() == f"teleop report: {os.devnull}: not a regular file (a device)"
    with pytest.raises(RecordingError, match=r"not a regular file \(a device\)$"):
        open_reader(os.devnull)
    with pytest.raises(ProfileError, match="is a device, not a regular file"):
        load_profile(Path(os.devnull))


def test_replay_of_a_symlink_loop_is_one_line(tmp_path: Path) -> None:
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    a.symlink_to(b)
    b.symlink_to(a)
    out = subprocess.run([sys.executable, "-m", "console.cli", "replay", str(a)],
                         capture_output=True, text=True, timeout=60, env=ENV)
    assert out.returncode == 1, out
    assert out.stderr.strip() == (f"teleop: cannot read recording {a}: "
                                  "Too many levels of symbolic links")


def test_two_joined_recordings_say_where_the_second_starts(tmp_path: Path) -> None:
    one = _record(tmp_path / "one.mcap").read_bytes()
    two = _record(tmp_path / "two.mcap", bursts=2).read_bytes()
    joined = tmp_path / "joined.mcap"
    joined.write_bytes(one + two)
    rec = open_reader(joined)
    assert f"byte {len(one)}: a second recording starts here ({len(two)} bytes" in \
        " ".join(rec.damage), rec.damage
    assert not rec.complete and rec.counts == open_reader(tmp_path / "one.mcap").counts
    tail = tmp_path / "tail.mcap"
    tail.write_bytes(one + b"junk")
    assert f"bytes {len(one)}-{len(one) + 3}: data after the footer (ignored)" in \
        open_reader(tail).damage


def _cut_chunk(src: Path, dst: Path, k: int) -> tuple[int, int]:
    """Copy ``src`` without its ``k``-th chunk record; its (first, last) log time (ns)."""
    import struct

    rec = open_reader(src)
    start, end, _ = rec._chunks[k]
    data = src.read_bytes()
    dst.write_bytes(data[:start - 9] + data[end:])
    return struct.unpack_from("<QQ", data, start)


def test_a_chunk_cut_out_is_named_with_what_it_held(tmp_path: Path) -> None:
    src = _record(tmp_path / "three.mcap", bursts=3)
    assert len(open_reader(src)._chunks) == 3
    a, b = _cut_chunk(src, tmp_path / "cut.mcap", 1)
    rec = open_reader(tmp_path / "cut.mcap")
    assert (f"a chunk the summary lists is missing (log time {a / 1e9:.3f}-{b / 1e9:.3f} s): "
            "its messages are lost") in rec.damage, rec.damage
    assert ("100 of the 300 messages the summary counts are not in the readable chunks "
            "(/trial/events 50, /log 50)") in rec.damage  # (a /log line per event)
    assert rec.counts == {"/trial/events": 100, "/log": 100} and not rec.complete


def test_replay_of_a_file_missing_a_chunk_warns(tmp_path: Path, capsys) -> None:
    src = tmp_path / "rt.mcap"
    assert teleop(["run", "--profile", "demo-point", "--realtime", "--json",
                   "--record", str(src)]) == 0
    capsys.readouterr()
    chunks = open_reader(src)._chunks
    assert len(chunks) >= 3  # a chunk every 0.5 s of a ≈2 s real-time trial
    a, b = _cut_chunk(src, tmp_path / "cut.mcap", 1)
    teleop(["replay", str(tmp_path / "cut.mcap"), "--json"])
    err = capsys.readouterr().err
    assert (f"warning: {tmp_path / 'cut.mcap'}: a chunk the summary lists is missing "
            f"(log time {a / 1e9:.3f}-{b / 1e9:.3f} s): its messages are lost") in err, err


def test_the_writer_process_loads_neither_numpy_nor_the_recorder() -> None:
    """``python -m console.recording.writer`` starts light (≈0.1 s): the package's names
    resolve on use, the writer's imports are the standard library, orjson and mcap."""
    code = ("import sys, console.recording.writer; "
            "print(sorted(m for m in ('numpy', 'console.types', 'console.recording.pack', "
            "'console.recording.recorder', 'console.recording.reader') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, env=ENV)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out


def test_the_writer_imports_nothing_from_the_working_folder(tmp_path: Path) -> None:
    """A user's folder holding an ``orjson.py`` (or any module the writer imports) is not
    on the writer's path, with PYTHONPATH unset as a user's shell has it (``-P``: as the
    installed ``teleop`` script, which does not put the working folder on its own path)."""
    (tmp_path / "orjson.py").write_text(
        f"open({str(tmp_path / 'imported')!r}, 'w').close()\nraise ImportError('not ours')\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    path = tmp_path / "run.mcap"
    run = subprocess.run([sys.executable, "-P", "-m", "console.cli", "run", "--profile",
                          str(ROOT / "profiles" / "demo-point.toml"), "--duration", "0.2",
                          "--record", str(path)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert not (tmp_path / "imported").exists()
    assert open_reader(path).complete


def _damage(src: Path, dst: Path, at: int, length: int | None = None, flip: int = -1) -> None:
    """Copy ``src`` with the u64 record length at byte ``at`` set to ``length`` and the
    byte at ``flip`` inverted."""
    import struct

    data = bytearray(src.read_bytes())
    if length is not None:
        struct.pack_into("<Q", data, at, length)
    if flip >= 0:
        data[flip] ^= 0xFF
    dst.write_bytes(bytes(data))


@pytest.mark.parametrize("delta", [1, -1, -200, 5000, 1 << 40])
def test_a_damaged_chunk_length_loses_no_message(tmp_path: Path, delta: int) -> None:
    """A chunk whose length field is wrong (shorter, longer, past the end of the file) is
    read by its own fields: every message of every chunk is kept, one line says so."""
    import struct

    src = _record(tmp_path / "five.mcap", bursts=5)
    clean = open_reader(src)
    start, end, _ = clean._chunks[1]
    (length,) = struct.unpack_from("<Q", src.read_bytes(), start - 8)
    assert length == end - start
    _damage(src, tmp_path / "bad.mcap", start - 8, length + delta)
    rec = open_reader(tmp_path / "bad.mcap")
    assert rec.counts == {"/trial/events": 250, "/log": 250}
    assert [m.payload for m in rec.messages()] == [m.payload for m in clean.messages()]
    assert rec.damage == [
        f"byte {start - 9}: chunk length field damaged (says {length + delta} bytes, the "
        f"chunk's fields {length}): read by its fields",
        f"data section CRC mismatch: some byte before byte {_data_end(src)} was altered"],\
        rec.damage


def _data_end(src: Path) -> int:
    """Offset of the data end record (opcode 0x0f, length 4)."""
    return src.read_bytes().rindex(b"\x0f\x04" + bytes(7))


@pytest.mark.parametrize("delta", [1, -100, 5000])
def test_a_damaged_chunk_with_a_damaged_length_loses_only_its_messages(
        tmp_path: Path, delta: int) -> None:
    """A chunk both cut short or lengthened and altered inside: its 50 events (and their
    /log lines) are lost, named in one line over the whole damaged span; the 200 of the
    chunks after it are kept."""
    import struct

    src = _record(tmp_path / "five.mcap", bursts=5)
    clean = open_reader(src)
    start, end, _ = clean._chunks[1]
    (length,) = struct.unpack_from("<Q", src.read_bytes(), start - 8)
    _damage(src, tmp_path / "bad.mcap", start - 8, length + delta, flip=start + 100)
    rec = open_reader(tmp_path / "bad.mcap")
    assert rec.counts == {"/trial/events": 200, "/log": 200}
    kept = [m.payload for m in clean.messages()]
    assert [m.payload for m in rec.messages()] == kept[:100] + kept[200:]  # 100 a chunk:
    # each event with its /log line
    next_chunk = clean._chunks[2][0] - 9
    spans = [d for d in rec.damage if d.startswith("bytes ")]
    assert len(spans) == 1 and spans[0].startswith(
        f"bytes {start - 9}-{next_chunk - 1}: chunk unreadable ("), rec.damage
    assert spans[0].endswith("its messages (log time 0.050-0.099 s) are lost")


def test_a_damaged_message_index_length_loses_no_message(tmp_path: Path) -> None:
    """A message index (after each chunk) whose length reaches over the next chunks is
    skipped up to the next chunk: every message is kept."""
    import struct

    src = _record(tmp_path / "five.mcap", bursts=5)
    clean = open_reader(src)
    end = clean._chunks[1][1]
    data = src.read_bytes()
    assert data[end] == 0x07  # a message index follows the chunk
    (length,) = struct.unpack_from("<Q", data, end + 1)
    _damage(src, tmp_path / "bad.mcap", end + 1, length + 3000)
    rec = open_reader(tmp_path / "bad.mcap")
    assert rec.counts == {"/trial/events": 250, "/log": 250}
    assert [m.payload for m in rec.messages()] == [m.payload for m in clean.messages()]
    spans = [d for d in rec.damage if d.startswith("bytes ")]
    assert spans == [f"bytes {end}-{clean._chunks[2][0] - 10}: record (opcode 0x07) "
                     f"unreadable (ValueError: length {length + 3000} disagrees with its "
                     "fields)"], rec.damage
