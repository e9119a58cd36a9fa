"""Recording: MCAP round trip (mcap's own readers, CRCs on), exact samples, overflow,
kill -9 at random moments, random truncations and bit flips, disk full."""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import json
import os
import random
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from scipy.spatial.transform import Rotation

from console import (
    Command,
    GestureReading,
    ModeEvent,
    RecordingError,
    RobotState,
    SafetyStatus,
    Sample,
)
from console.recording import (
    CHANNELS,
    END_RECORD,
    INPUT_TOPICS,
    SESSION_RECORD,
    Recorder,
    open_reader,
    sample_from_json,
)
from console.types import Status

ROOT = Path(__file__).resolve().parent.parent
PROFILE = "[operator]\nname = 'rec-test'\n"


def _pose(rng: np.random.Generator) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    t[:3, 3] = rng.normal(size=3)
    return t


def _samples() -> list[Sample]:
    g = GestureReading(3, "clutch", -4.25, -30.0, 2, 5)
    return [
        Sample(t_ns=1_000, source="hand", kind="hands",
               values={"palm": np.array([0.1, np.nan, -np.inf]),
                       "joints": np.arange(15, dtype=np.float32).reshape(5, 3) / 7,
                       "empty": np.zeros((0, 3)), "scalar": np.array(2.5),
                       "ids": np.array([1, 2, 3], dtype=np.int64),
                       "flags": np.array([True, False])},
               events=(ModeEvent.START, ModeEvent.GRIPPER_CLOSE), gesture=g),
        Sample(t_ns=3_000, source="arm", kind="imu",
               values={"quat": np.array([[1.0, 0, 0, 0], [0.5, 0.5, 0.5, 0.5]]),
                       "gyro": np.full((2, 3), 1e-300)},
               valid=False, reason="unnormalised quaternion"),
        Sample(t_ns=5_000, source="keys", kind="keys", values={}, motion=False,
               events=(ModeEvent.STOP,)),
        Sample(t_ns=7_000, source="script", kind="eef", values={"target": np.ones(3) / 3}),
    ]


def _assert_same_sample(a: Sample, b: Sample) -> None:
    assert (a.t_ns, a.source, a.kind, a.events, a.valid, a.reason, a.gesture, a.motion) == (
        b.t_ns, b.source, b.kind, b.events, b.valid, b.reason, b.gesture, b.motion)
    assert set(a.values) == set(b.values)
    for k in a.values:
        x, y = np.asarray(a.values[k]), b.values[k]
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert x.tobytes() == y.tobytes(), k  # bit-exact, NaN and inf included


def _full_session(path: Path, ticks: int = 300) -> dict:
    """Record every channel; return what was logged (for comparison)."""
    rng = np.random.default_rng(7)
    rec = Recorder(path, metadata={"profile": PROFILE, "seed": 42, "calibration_id": "cal-1",
                                   "gesture_model_id": "gmm-abc", "plugins": {"x": "1.0"}},
                   attachments={"gestures.npz": ("application/x-npz", b"\x00\x01model"),
                                "calibration.json": ("application/json", b'{"ok": true}')},
                   chunk_seconds=0.05)
    logged: dict[str, list] = {t: [] for t in CHANNELS}
    samples = _samples()
    for k in range(ticks):
        t = k * 2_000_000
        s = samples[k % len(samples)]
        rec.log_sample(s, t)
        logged["/input/" + {"hands": "hands", "imu": "imu", "keys": "keys",
                            "eef": "eef"}[s.kind]].append((t, s))
        if s.gesture is not None:  # log_sample records it too
            logged["/gesture"].append((t, s.gesture))
        pose = _pose(rng)
        payloads = {
            "/gesture": GestureReading(1, "start", -1.0, -30.0, 5, 5),
            "/mode": {"mode": "COARSE", "previous": "STANDBY", "event": ModeEvent.START},
            "/command/raw": Command(rng.normal(size=6), 0.5),
            "/command/governed": {"twist": rng.normal(size=6), "gripper": None,
                                  "reanchor": False},
            "/safety": SafetyStatus(Status.FORCE_GATED, frozenset({Status.FORCE_GATED}),
                                    frozenset(), "x gated"),
            "/robot/joint_states": {"position": rng.normal(size=6),
                                    "velocity": rng.normal(size=6), "gripper": np.float64(0.02)},
            "/robot/eef": {"pose": pose},
            "/tf": {"frames": {"tool": pose, "cylinder": np.array([0.4, 0, 0.1, 1, 0, 0, 0.0])}},
            "/robot/wrench": {"force": rng.normal(size=3), "torque": rng.normal(size=3)},
            "/feedback/vibration": {"vibration_hz": np.array([10.0, 0, 250])},
            "/operator/truth": {"position": rng.normal(size=3), "frame_id": "G"},
            "/trial/events": {"event": "trial_start", "trial": 1},
            "/trial/result": {"trial": 1, "scale": "5:4", "result": {"success": True}},
        }
        for topic, p in payloads.items():
            rec.log(topic, t, p)
            logged[topic].append((t, p))
            if topic in ("/trial/events", "/safety", "/mode"):  # the writer adds a /log line
                logged["/log"].append((t, topic))
    rec.close()
    assert rec.error == "" and rec.dropped == 0
    return logged


def test_round_trip_with_the_mcap_readers(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    logged = _full_session(path)
    n_expected = {t: len(v) for t, v in logged.items() if v}
    # the seeking reader, chunk CRCs validated
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.id: c.topic for c in summary.channels.values()}
        assert set(topics.values()) == set(CHANNELS)
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "json" and schema.encoding == "jsonschema"
            assert schema.name == CHANNELS[ch.topic][0]
            assert json.loads(schema.data) == CHANNELS[ch.topic][1]
        counts = {topics[c]: n for c, n in summary.statistics.channel_message_counts.items()}
        assert counts == n_expected
        got: dict[str, list] = {}
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            got.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        atts = {a.name: (a.media_type, a.data) for a in reader.iter_attachments()}
    assert {t: len(v) for t, v in got.items()} == n_expected
    assert meta[SESSION_RECORD]["profile"] == PROFILE
    assert meta[SESSION_RECORD]["profile_sha256"] == __import__("hashlib").sha256(
        PROFILE.encode()).hexdigest()
    assert meta[SESSION_RECORD]["seed"] == "42"
    assert meta[SESSION_RECORD]["gesture_model_id"] == "gmm-abc"
    assert meta[END_RECORD]["complete"] == "true"
    assert atts["gestures.npz"] == ("application/x-npz", b"\x00\x01model")
    assert atts["calibration.json"][1] == b'{"ok": true}'
    # the streaming reader validates chunk CRCs and the data-section CRC
    with open(path, "rb") as f:
        recs = list(StreamReader(f, validate_crcs=True).records)
    assert sum(type(r).__name__ == "Message" for r in recs) == sum(n_expected.values())
    # Foxglove poses: compare with scipy's independent matrix -> quaternion
    for (t, sent), (lt, msg) in zip(logged["/robot/eef"], got["/robot/eef"], strict=True):
        assert t == lt and msg["frame_id"] == "base"
        assert msg["timestamp"] == {"sec": t // 10**9, "nsec": t % 10**9}
        o = msg["pose"]["orientation"]
        ref = Rotation.from_matrix(sent["pose"][:3, :3]).as_quat()  # x, y, z, w
        q = np.array([o["x"], o["y"], o["z"], o["w"]])
        assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-12
        p = msg["pose"]["position"]
        assert [p["x"], p["y"], p["z"]] == sent["pose"][:3, 3].tolist()
    tf = got["/tf"][0][1]["transforms"]
    assert [x["child_frame_id"] for x in tf] == ["tool", "cylinder"]
    assert tf[1]["rotation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    # plain channels keep their exact floats and names
    cmd = got["/command/raw"][3][1]
    assert cmd["twist"] == logged["/command/raw"][3][1].twist.tolist()
    assert got["/safety"][0][1]["code"] == "FORCE_GATED"
    assert got["/mode"][0][1]["event"] == "START"
    # our tolerant reader agrees and rebuilds the samples bit-exactly
    rec = open_reader(path)
    assert rec.complete and rec.damage == [] and rec.counts == n_expected
    samples = rec.samples()
    want = sorted((t, s) for t in logged if t.startswith("/input/") for t, s in logged[t])
    assert len(samples) == len(want)
    for (t1, a), (t2, b) in zip(want, samples, strict=True):
        assert t1 == t2
        _assert_same_sample(a, b)


def _tick(rng: np.random.Generator, k: int) -> tuple:
    """(raw, governed, code, state, vibration, tf) of tick ``k``: the usual record, and
    every few ticks an odd one (non-finite floats, float32 joints, a Fortran-order pose,
    NumPy scalars, contacts, six joints instead of seven, the status code as a Status, the
    vibration as an array)."""
    joints = 6 if k % 17 in (12, 13) else 7
    q = rng.normal(size=joints)
    qd = (rng.normal(size=joints).astype(np.float32) if k % 11 == 6
          else rng.normal(size=joints))
    eef = _pose(rng)
    eef = np.asfortranarray(eef) if k % 11 == 7 else eef
    force = rng.normal(size=3)
    if k % 11 == 5:
        force[1] = np.nan
        q[0] = -np.inf
    if k % 11 == 9:
        eef[0, 0] = np.nan
    state = RobotState(
        t_ns=k, q=q, qd=qd, eef=eef, eef_twist=np.zeros(6), jacobian=None, force=force,
        torque=rng.normal(size=3), gripper=np.float64(0.01 * k) if k % 4 == 0 else 0.02,
        objects={"cylinder": np.r_[rng.normal(size=3), 1.0, 0, 0, 0], "box": rng.normal(size=7)},
        contacts=frozenset({("robot", "object"), ("object", "table")}) if k % 3 else frozenset())
    raw = Command(rng.normal(size=6), None if k % 2 else 0.25 * (k % 5), reanchor=k % 7 == 0)
    governed = Command(raw.twist * 0.5, raw.gripper if k % 8 else np.float32(0.5))
    vibration = (float(k), 0.0, 250.0) if k % 2 else (np.float64(1.5), 2.0, 3.0)
    vibration = np.array([1.0, 2.0, 3.0]) if k % 23 == 1 else vibration  # not a tuple
    code = Status.FORCE_GATED if k % 13 == 4 else ("OK", "FORCE_GATED")[k % 2]
    return raw, governed, code, state, vibration if k % 5 else None, k % 3 == 0


def _log_tick_as_the_engine_did(rec: Recorder, t: int, raw, governed, code, st, vibration,
                                tf, links=None, operator=None) -> None:
    """The engine's per-tick channels as single ``log`` calls (before ``log_tick``)."""
    rec.log("/command/raw", t, raw)
    rec.log("/command/governed", t, {"twist": governed.twist, "gripper": governed.gripper,
                                     "code": code})
    rec.log("/robot/joint_states", t, {"position": st.q, "velocity": st.qd,
                                       "gripper": st.gripper})
    rec.log("/robot/eef", t, {"pose": st.eef})
    if tf:
        rec.log("/tf", t, {"frames": {"tool": st.eef, **st.objects}, "links": links,
                           "operator": operator})
    rec.log("/robot/wrench", t, {"force": st.force, "torque": st.torque,
                                 "contacts": sorted("-".join(c) for c in st.contacts)})
    if tf:
        rec.log("/scene/force", t, {"force": st.force, "eef": st.eef, "code": code})
        rec.log("/robot/force", t, {"force": st.force})
    if vibration is not None:
        rec.log("/feedback/vibration", t, {"vibration_hz": vibration})


def _mcap_messages(path: Path) -> tuple[list[tuple[str, int, bytes]], dict[str, int]]:
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.id: c.topic for c in summary.channels.values()}
        counts = {topics[c]: n for c, n in summary.statistics.channel_message_counts.items()}
        return [(channel.topic, message.log_time, message.data) for _, channel, message
                in reader.iter_messages(log_time_order=False)], counts


def test_log_tick_writes_the_messages_of_single_logs_byte_for_byte(tmp_path: Path) -> None:
    """One ``log_tick`` record per tick = the per-channel ``log`` calls it replaced: same
    topics, order, log times and JSON bytes, odd values included, with other messages
    logged between the ticks."""
    rng = np.random.default_rng(3)
    ticks = [_tick(rng, k) for k in range(400)]
    samples = _samples()
    one, ref = Recorder(tmp_path / "one.mcap", metadata={}), Recorder(tmp_path / "ref.mcap",
                                                                      metadata={})
    touching = set()  # a mutable contact set, changed in place between ticks
    for k, (raw, governed, code, st, vibration, tf) in enumerate(ticks):
        t = 1_000_000_000 + k * 2_000_000
        if k % 13 > 10:
            touching.clear()
            touching.add(("robot", f"object{k}"))
            st = dataclasses.replace(st, contacts=touching)
        for rec in (one, ref):
            if k % 3 == 1:
                rec.log_sample(samples[k % len(samples)], t)
            if k % 7 == 2:
                rec.log("/mode", t, {"event": "START", "from": "STANDBY", "to": "COARSE"})
        links = operator = None
        if tf and k % 4 == 0:  # with the backend's links and the mapper's frames
            shoulder = np.eye(4)
            shoulder[:3, 3] = (0.0, 0.0, 0.16)
            links = {"shoulder": ("base", shoulder), "tool": ("shoulder", st.eef)}
            operator = {"hand": ("G", np.eye(4))}
        one.log_tick(t, raw, governed, code, st, vibration, tf, links, operator)
        _log_tick_as_the_engine_did(ref, t, raw, governed, code, st, vibration, tf, links,
                                    operator)
        if k % 7 == 2:
            for rec in (one, ref):
                rec.log("/trial/events", t, {"event": "touch", "trial": 1})
    one.close()
    ref.close()
    assert one.error == ref.error == "" and one.dropped == ref.dropped == 0
    got, got_counts = _mcap_messages(tmp_path / "one.mcap")
    want, want_counts = _mcap_messages(tmp_path / "ref.mcap")
    assert got_counts == want_counts and want_counts["/tf"] == want_counts["/scene/force"] == 134
    assert want_counts["/input/hands"] == 33 and want_counts["/mode"] == 57
    assert len(got) == len(want) == sum(want_counts.values())
    for g, w in zip(got, want, strict=True):
        assert g == w
    # the odd values arrived as the strings of the JSON convention
    wrench = [json.loads(d) for topic, _, d in got if topic == "/robot/wrench"]
    assert wrench[5]["force"][1] == "NaN" and wrench[1]["contacts"] == ["object-table",
                                                                        "robot-object"]
    joints = [json.loads(d) for topic, _, d in got if topic == "/robot/joint_states"]
    assert joints[5]["position"][0] == "-Infinity"
    assert joints[6]["velocity"] == ticks[6][3].qd.tolist()  # float32, exactly
    assert [len(joints[k]["position"]) for k in (11, 12, 13, 14)] == [7, 6, 6, 7]
    governed = [json.loads(d) for topic, _, d in got if topic == "/command/governed"]
    assert governed[4]["code"] == "FORCE_GATED" and governed[3]["code"] == "FORCE_GATED"


def test_log_tick_packs_numpy_scalars_in_the_vibration_as_log_does(tmp_path: Path) -> None:
    """Plain scalars everywhere but in the vibration tuple (NumPy scalars there, which
    marshal would write as bytes): the same JSON bytes as the ``log`` calls."""
    rng = np.random.default_rng(5)
    one, ref = Recorder(tmp_path / "one.mcap", metadata={}), Recorder(tmp_path / "ref.mcap",
                                                                      metadata={})
    for k in range(40):
        state = RobotState(t_ns=k, q=rng.normal(size=6), qd=rng.normal(size=6),
                           eef=_pose(rng), eef_twist=np.zeros(6), jacobian=None,
                           force=rng.normal(size=3), torque=rng.normal(size=3), gripper=0.02)
        raw = Command(rng.normal(size=6), 0.5)
        governed = Command(raw.twist * 0.5, 0.5)
        vibration = ((float(k), 2.0, 3.0) if k % 4 else
                     (np.float64(k + 0.5), np.float32(2.5), np.int64(3)))
        t = 1_000_000_000 + k * 2_000_000
        one.log_tick(t, raw, governed, "OK", state, vibration)
        _log_tick_as_the_engine_did(ref, t, raw, governed, "OK", state, vibration, False)
    one.close()
    ref.close()
    got, _ = _mcap_messages(tmp_path / "one.mcap")
    want, counts = _mcap_messages(tmp_path / "ref.mcap")
    assert counts["/feedback/vibration"] == 40 and got == want
    vib = [json.loads(d) for topic, _, d in got if topic == "/feedback/vibration"]
    assert vib[0]["vibration_hz"] == [0.5, 2.5, 3] and vib[1]["vibration_hz"] == [1.0, 2.0, 3.0]


def test_log_sample_writes_the_sample_its_gesture_and_truth_byte_for_byte(
        tmp_path: Path) -> None:
    """One ``log_sample`` record = the three ``log`` calls the engine made for a sample:
    the input, its gesture reading (at the tick's time) and its truth (at the sample's)."""
    g = GestureReading(np.int64(4), "fine", np.float64(-np.inf), -30.0, 1, 15)
    truth_samples = [
        Sample(t_ns=900, source="hand", kind="hands", gesture=g,
               values={"truth": np.array([0.1, -0.2, np.nan]), "left_present": np.array(1.0)}),
        Sample(t_ns=950, source="op", kind="eef", values={"truth": np.arange(3)}),
    ]
    one, ref = Recorder(tmp_path / "one.mcap", metadata={}), Recorder(tmp_path / "ref.mcap",
                                                                      metadata={})
    for k, s in enumerate((_samples() + truth_samples) * 5):
        t = 1_000_000_000 + k * 2_000_000
        one.log_sample(s, t)
        ref.log(INPUT_TOPICS[s.kind], t, s)
        if s.gesture is not None:
            ref.log("/gesture", t, s.gesture)
        if "truth" in s.values:
            ref.log("/operator/truth", s.t_ns, {"position": s.values["truth"]})
    one.close()
    ref.close()
    assert one.error == ref.error == "" and one.dropped == ref.dropped == 0
    got, got_counts = _mcap_messages(tmp_path / "one.mcap")
    want, want_counts = _mcap_messages(tmp_path / "ref.mcap")
    assert got_counts == want_counts
    assert (want_counts["/gesture"], want_counts["/operator/truth"]) == (10, 10)
    assert got == want
    gesture = [json.loads(d) for topic, _, d in got if topic == "/gesture"][1]
    assert gesture["label"] == 4 and gesture["log_likelihood"] == "-Infinity"
    truth = [(t, json.loads(d)) for topic, t, d in got if topic == "/operator/truth"]
    assert truth[1] == (950, {"position": [0, 1, 2]})


def test_log_tick_packs_numpy_scalars_as_log_does(tmp_path: Path) -> None:
    """Every tick's grippers and reanchor NumPy scalars (one type pattern for the whole
    batch): recorded as ``log`` records them, not as their raw bytes."""
    rng = np.random.default_rng(5)
    one, ref = Recorder(tmp_path / "one.mcap", metadata={}), Recorder(tmp_path / "ref.mcap",
                                                                      metadata={})
    for k in range(60):
        raw, governed, code, st, _, _ = _tick(rng, 1)
        raw = Command(raw.twist, np.float64(0.125 * k), reanchor=np.bool_(k % 2))
        governed = Command(governed.twist, np.float32(0.5))
        st = dataclasses.replace(st, gripper=np.float64(0.001 * k))
        t = k * 2_000_000
        one.log_tick(t, raw, governed, code, st)
        _log_tick_as_the_engine_did(ref, t, raw, governed, code, st, None, False)
    one.close()
    ref.close()
    got, _ = _mcap_messages(tmp_path / "one.mcap")
    want, _ = _mcap_messages(tmp_path / "ref.mcap")
    assert got == want
    first = [json.loads(d) for topic, _, d in got if topic == "/command/raw"][1]
    assert first["gripper"] == 0.125 and first["reanchor"] is True


def test_the_recorder_keeps_its_attributes_inline(tmp_path: Path) -> None:
    """CPython 3.11 keeps an instance's attributes in a compact array only up to 29 of
    them; beyond, every attribute access in the log calls goes through a dict."""
    rec = Recorder(tmp_path / "a.mcap", metadata={})
    try:
        assert len(vars(rec)) <= 29, sorted(vars(rec))
    finally:
        rec.close()


def test_log_tick_overflow_drops_whole_records_and_counts_them(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    raw, governed, code, st, _, _ = _tick(rng, 1)
    rec = Recorder(tmp_path / "o.mcap", metadata={}, max_queue=2000, backpressure=False)
    time.sleep(0.3)
    os.kill(rec._proc.pid, signal.SIGSTOP)  # the writer stalls (a slow disk)
    try:
        n = 10_000
        for k in range(n):
            rec.log_tick(k * 2_000_000, raw, governed, code, st)
        assert rec.dropped > 0
    finally:
        os.kill(rec._proc.pid, signal.SIGCONT)
    rec.close()
    r = open_reader(tmp_path / "o.mcap")
    assert set(r.counts) == {"/command/raw", "/command/governed", "/robot/joint_states",
                             "/robot/eef", "/robot/wrench"}
    assert len(set(r.counts.values())) == 1  # records are kept or dropped whole
    assert sum(r.counts.values()) + rec.dropped == 5 * n and rec.dropped % 5 == 0
    assert int(r.end["dropped"]) == rec.dropped and r.complete


def test_encoded_json_keeps_exact_values_and_never_raises() -> None:
    """orjson for speed; the standard library for what orjson refuses; ``_error`` for
    what neither can encode; non-finite floats as strings, never ``null``."""
    from console.recording import _pack, encode_message

    def enc(topic: str, payload: object) -> object:
        return json.loads(encode_message(topic, 7, _pack(payload)))

    x = np.array([0.1 + 0.2, 1e-5, -0.0, 5e-324, np.nan, np.inf, -np.inf])
    got = enc("/robot/wrench", {"force": x, "k": 2**70, "s": "\ud800 µ", "g": None,
                                "nested": [{"v": float("nan")}, (1.5, -np.inf)]})
    assert got["force"][:4] == [0.30000000000000004, 1e-05, 0.0, 5e-324]
    assert str(got["force"][2]) == "-0.0"  # the sign survives
    assert got["force"][4:] == ["NaN", "Infinity", "-Infinity"]
    assert got["k"] == 2**70 and got["s"] == "\ud800 µ" and got["g"] is None
    assert got["nested"] == [{"v": "NaN"}, [1.5, "-Infinity"]]
    bad = enc("/robot/eef", {"pose": np.zeros((2, 2))})  # not a pose
    assert set(bad) == {"_error"} and "4x4" in bad["_error"]


def test_sample_json_round_trip_is_exact_for_odd_values() -> None:
    from console.recording import _pack_sample, _sample_json

    for s in _samples():
        back = sample_from_json(json.loads(json.dumps(_sample_json(_pack_sample(s)),
                                                      allow_nan=False)))
        _assert_same_sample(s, back)


def test_bad_arguments_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="attachment 'm'"):
        Recorder(tmp_path / "a.mcap", metadata={}, attachments={"m": b"raw"})  # type: ignore
    assert not (tmp_path / "a.mcap").exists()  # refused before the file is made
    with pytest.raises(RecordingError, match="cannot create recording"):
        Recorder(tmp_path / "a.mcap" / "x" / "b.mcap", metadata={}) if (
            tmp_path / "a.mcap").write_bytes(b"") is not None else None
    rec = Recorder(tmp_path / "c.mcap", metadata={})
    with pytest.raises(RecordingError, match="unknown recording topic '/nope'.*/robot/eef"):
        rec.log("/nope", 0, {})
    rec.close(complete=False, reason="operator aborted")
    with pytest.raises(RecordingError, match="after the recording was closed"):
        rec.log("/robot/eef", 0, {"pose": np.eye(4)})
    raw, governed, code, st, _, _ = _tick(np.random.default_rng(0), 1)
    with pytest.raises(RecordingError, match=r"log_tick\(\) after the recording was closed"):
        rec.log_tick(0, raw, governed, code, st)
    r = open_reader(tmp_path / "c.mcap")
    assert r.closed and not r.complete
    assert any("operator aborted" in d for d in r.damage)
    with pytest.raises(RecordingError, match="cannot read recording"):
        open_reader(tmp_path / "missing.mcap")


@pytest.mark.timing
def test_log_never_blocks_and_overflow_is_counted(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "o.mcap", metadata={}, max_queue=2000, backpressure=False)
    time.sleep(0.3)
    os.kill(rec._proc.pid, signal.SIGSTOP)  # the writer stalls (a slow disk)
    # as in the engine's loop (Session.run_realtime): the heap frozen, so a collection
    # scans only what the loop allocates, not every module the test session imported
    gc.collect()
    gc.freeze()
    try:
        worst = 0.0
        n = 30_000
        for k in range(n):
            t0 = time.perf_counter()
            rec.log("/robot/wrench", k, {"force": np.ones(3), "torque": np.zeros(3)})
            worst = max(worst, time.perf_counter() - t0)
        assert rec.dropped > 0
    finally:
        gc.unfreeze()
        os.kill(rec._proc.pid, signal.SIGCONT)
    rec.close()
    assert worst < 0.02, f"log() blocked {worst * 1e3:.1f} ms"
    r = open_reader(tmp_path / "o.mcap")
    assert r.counts["/robot/wrench"] + rec.dropped == n
    assert int(r.end["dropped"]) == rec.dropped and r.complete


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux only")
@pytest.mark.parametrize("loop", ["first", "last", None])
def test_the_writer_process_keeps_off_the_loop_core(tmp_path: Path, monkeypatch, loop) -> None:
    """A real-time loop claims the core it gives the recorder (``loop_core``), else the
    last: the writer process keeps to the others, whatever ``TELEOP_RT_CORE`` says."""
    cores = sorted(os.sched_getaffinity(0))
    monkeypatch.setenv("TELEOP_RT_CORE", str(cores[0]))  # read once, by the console, not here
    given = None if loop is None else cores[0 if loop == "first" else -1]
    rec = Recorder(tmp_path / "a.mcap", metadata={}, loop_core=given)
    try:
        got = os.sched_getaffinity(rec._proc.pid)
    finally:
        rec.close()
    taken = cores[0] if loop == "first" else cores[-1]
    assert got == ({c for c in cores if c != taken} if len(cores) >= 2 else set(cores))


def test_recording_resumes_once_the_writer_catches_up(tmp_path: Path) -> None:
    """After an overflow the queue drains again: what is logged once the writer is back
    is all in the file (no dropping until the end)."""
    rec = Recorder(tmp_path / "o.mcap", metadata={}, max_queue=2000, backpressure=False)
    time.sleep(0.3)
    os.kill(rec._proc.pid, signal.SIGSTOP)
    try:
        for k in range(30_000):
            rec.log("/robot/wrench", k, {"force": np.ones(3), "torque": np.zeros(3)})
        lost = rec.dropped
        assert lost > 0
    finally:
        os.kill(rec._proc.pid, signal.SIGCONT)
    time.sleep(0.5)  # the writer empties the pipe
    for k in range(30_000, 31_000):
        rec.log("/robot/wrench", k, {"force": np.ones(3), "torque": np.zeros(3)})
        time.sleep(0.0002)
    rec.close()
    assert rec.dropped == lost
    times = [m.log_time_ns for m in open_reader(tmp_path / "o.mcap").messages()]
    assert times[-1000:] == list(range(30_000, 31_000))


def test_simulated_time_waits_for_room_instead_of_dropping(tmp_path: Path) -> None:
    """Default backpressure: a log clock far ahead of the wall clock (simulated time)
    waits; a real-time caller (backpressure=False) drops and counts."""
    for bp, path in ((None, tmp_path / "sim.mcap"), (False, tmp_path / "rt.mcap")):
        rec = Recorder(path, metadata={}, max_queue=100, backpressure=bp)
        for k in range(5_000):
            rec.log("/robot/wrench", k * 2_000_000, {"force": np.ones(3), "torque": np.ones(3)})
        rec.close()
        n = open_reader(path).counts["/robot/wrench"]
        assert n + rec.dropped == 5_000
        if bp is None:
            assert rec.dropped == 0
        else:
            assert rec.dropped > 0


DRIVER = textwrap.dedent("""
    # Forks recording sessions on demand ("PATH" lines on stdin), so each costs no start-up.
    import os, signal, sys, time, numpy as np
    from console import Sample
    signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # reap killed sessions
    host = os.getpid()
    for line in sys.stdin:
        path = line.strip()
        if os.fork():
            continue
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        os.setsid()
        from console.recording import Recorder
        rec = Recorder(path, metadata={"seed": 1})
        os.write(1, f"{path} {os.getpid()} {rec._proc.pid}\\n".encode())
        period = 2_000_000
        t0 = time.monotonic_ns()
        k = 0
        q = np.linspace(0, 1, 6)
        while True:  # a 500 Hz real-time session until killed
            if k % 50 == 0 and os.getppid() != host:  # the test ended: never outlive it
                os._exit(0)
            now = time.monotonic_ns()
            if k % 5 == 0:
                rec.log_sample(Sample(t_ns=now, source="hand", kind="hands",
                                      values={"palm": q[:3] + k}), now)
            rec.log("/command/raw", now, {"twist": q * k, "gripper": 0.5})
            rec.log("/robot/joint_states", now, {"position": q + k, "velocity": q})
            rec.log("/robot/wrench", now, {"force": q[:3], "torque": q[3:]})
            k += 1
            delay = t0 + k * period - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay / 1e9)
""")


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie nobody reaped counts as ended)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _stream_last_time(path: Path) -> tuple[int, int]:
    """(messages, last log time) read by mcap's StreamReader (CRCs on) up to the damage."""
    n = last = 0
    with open(path, "rb") as f:
        try:
            for r in StreamReader(f, validate_crcs=True).records:
                if type(r).__name__ == "Message":
                    n += 1
                    last = max(last, r.log_time)
        except Exception:  # noqa: BLE001 - a killed file ends mid-record: that is the point
            pass
    return n, last


def test_kill_minus_9_loses_at_most_one_second(tmp_path: Path) -> None:
    """50 kills at random moments (1.05-1.6 s into a 500 Hz real-time session), ten
    sessions at a time: half kill the console process only, half both processes."""
    script = tmp_path / "driver.py"
    script.write_text(DRIVER)
    host = subprocess.Popen([sys.executable, str(script)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, bufsize=1,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    rnd = random.Random(2026)
    worst = 0.0
    todo = [tmp_path / f"k{i}.mcap" for i in range(50)]
    group = {p.name: i % 2 == 0 for i, p in enumerate(todo)}
    live: dict[str, list] = {}  # name -> [session pid, writer pid, kill time]
    starting = 0
    checked = 0
    pending = ""
    give_up = time.monotonic() + 240
    try:
        while todo or live or starting:
            assert time.monotonic() < give_up, f"sessions never reported: {starting}"
            while todo and len(live) + starting < 10:
                host.stdin.write(f"{todo.pop(0)}\n")
                starting += 1
            next_kill = min((v[2] for v in live.values()), default=time.monotonic() + 0.05)
            r, _, _ = select.select([host.stdout], [], [],
                                    max(0.0, min(0.05, next_kill - time.monotonic())))
            if r:  # raw reads: a buffered readline would hide later lines from select
                pending += os.read(host.stdout.fileno(), 65536).decode()
            while "\n" in pending:
                line, pending = pending.split("\n", 1)
                path, pid, writer = line.split()  # the recorder is open
                live[Path(path).name] = [int(pid), int(writer),
                                         time.monotonic() + rnd.uniform(1.05, 1.6)]
                starting -= 1
            for name in [n for n, v in live.items() if v[2] <= time.monotonic()]:
                pid, writer, _ = live.pop(name)
                kill_ns = time.monotonic_ns()
                if group[name]:
                    os.killpg(pid, signal.SIGKILL)
                else:
                    os.kill(pid, signal.SIGKILL)
                deadline = time.monotonic() + 10
                while time.monotonic() < deadline and (
                        _alive(pid) or (group[name] and _alive(writer))):
                    time.sleep(0.01)
                while not group[name] and time.monotonic() < deadline and _alive(writer):
                    time.sleep(0.02)  # the orphaned writer finishes the file
                path = tmp_path / name
                n, last = _stream_last_time(path)
                rec = open_reader(path)
                assert n > 0 and rec.counts, path
                lost = (kill_ns - rec.t_end_ns) / 1e9
                worst = max(worst, lost)
                assert lost <= 1.0, f"{name}: {lost:.3f} s lost"
                assert last == rec.t_end_ns  # the library's reader sees the same data
                assert not rec.complete and rec.damage
                if not group[name]:  # the writer survived: a proper footer, incomplete
                    assert rec.closed and rec.end["complete"] == "false", rec.damage
                checked += 1
    finally:
        for pid, *_ in live.values():
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pid, signal.SIGKILL)
        host.kill()
        host.wait()
    assert checked == 50
    print(f"worst loss over 50 kills: {worst:.3f} s")


def test_random_truncations_and_bit_flips_never_crash(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    _full_session(path, ticks=60)
    data = path.read_bytes()
    clean = open_reader(data)
    assert clean.complete
    ref = [(m.topic, m.log_time_ns, m.payload) for m in clean.messages()]
    rnd = random.Random(7)
    detected = 0
    for i in range(300):  # test_report.py runs 1,000 more through `teleop report`
        buf = bytearray(data)
        mode = i % 3
        if mode in (0, 2):
            del buf[rnd.randrange(0, len(buf)):]
        if mode in (1, 2) and buf:
            for _ in range(rnd.choice((1, 1, 2, 8))):
                j = rnd.randrange(len(buf))
                buf[j] ^= 1 << rnd.randrange(8)
        rec = open_reader(bytes(buf))  # must not raise
        got = [(m.topic, m.log_time_ns, m.payload) for m in rec.messages()]
        rec.samples()
        json.dumps(rec.summary())
        if bytes(buf) != data:
            assert not rec.complete
            if rec.damage:
                detected += 1
            else:  # undetected only where nothing that matters changed
                assert got == ref
        if mode == 0:  # a pure truncation: what is read is a prefix of the original
            assert got == ref[:len(got)]
            assert rec.damage
    assert detected > 270


DISK_FULL = textwrap.dedent("""
    import json, resource, signal, sys, time, numpy as np
    from console.recording import Recorder
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    # 400 kB: room for a chunk or two (0.05 s of this logging rate is ≈ 200 kB compressed)
    resource.setrlimit(resource.RLIMIT_FSIZE, (400_000, resource.RLIM_INFINITY))
    rec = Recorder(sys.argv[1], metadata={"seed": 1}, chunk_seconds=0.05)
    k = 0
    t_fail = None
    while k < 200_000:
        rec.log("/robot/joint_states", k, {"seq": k, "position": np.random.rand(6)})
        k += 1
        if k % 200 == 0:
            time.sleep(0.002)
        if rec.error and t_fail is None:
            t_fail = k
        if t_fail is not None and k > t_fail + 1000:
            break
    rec.close()
    print(json.dumps({"logged": k, "dropped": rec.dropped, "error": rec.error,
                      "written": rec.messages_written}))
""")


def test_disk_full_is_a_clear_error_and_keeps_what_was_written(tmp_path: Path) -> None:
    script = tmp_path / "full.py"
    script.write_text(DISK_FULL)
    path = tmp_path / "full.mcap"
    out = subprocess.run([sys.executable, str(script), str(path)], capture_output=True,
                         text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert "File too large" in res["error"] and str(path) in res["error"]
    assert "incomplete" in res["error"]
    assert path.stat().st_size <= 400_000
    rec = open_reader(path)
    assert not rec.closed and not rec.complete
    assert any("no footer" in d for d in rec.damage)
    seqs = [m.payload["seq"] for m in rec.messages(["/robot/joint_states"])]
    assert seqs == list(range(len(seqs))) and len(seqs) > 1000  # nothing before it lost
    assert len(seqs) == res["written"]
    assert res["written"] + res["dropped"] == res["logged"]  # every loss is counted
    n, _ = _stream_last_time(path)
    assert n == len(seqs)


def test_a_value_json_cannot_hold_is_recorded_as_its_repr(tmp_path: Path) -> None:
    """bytes, a date, a plugin's own object: its ``repr``, in metadata and in messages."""
    import datetime

    when = datetime.date(2026, 12, 22)
    path = tmp_path / "r.mcap"
    rec = Recorder(path, metadata={"seed": 1, "started": when})
    rec.log("/trial/events", 1_000, {"event": "note", "blob": b"\x00\x01", "when": when})
    rec.close()
    read = open_reader(path)
    [m] = [m for m in read.messages(["/trial/events"])]
    assert m.payload["blob"] == repr(b"\x00\x01") and m.payload["when"] == repr(when)
    assert json.loads(read.session["started"]) == repr(when)  # metadata values are JSON
