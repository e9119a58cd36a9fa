"""Recordings Foxglove shows as they are: every ``foxglove.*`` message checked against
foxglove-sdk's own definitions, the arm's links on ``/tf`` against MuJoCo's kinematics,
the scene against the compiled model, ``/log``, ``/mode/state`` and the layout file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from console.recording import CHANNELS, Recorder, open_reader
from console.types import Command, RobotState, Status
from tests.foxglove_schemas import problems, sdk_schema

pytest.importorskip("foxglove")
mujoco = pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[1]
FOXGLOVE = sorted({name for name, _ in CHANNELS.values() if name.startswith("foxglove.")})


@pytest.fixture(scope="module")
def leap_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """demo-leap (MuJoCo arm, Leap operator) for 1 s of simulated time."""
    from console.engine.session import Session
    from console.profiles import load_profile

    path = tmp_path_factory.mktemp("fox") / "leap.mcap"
    session = Session(load_profile(str(ROOT / "profiles" / "demo-leap.toml")), record=path)
    session.open()
    try:
        session.run(duration_s=1.0)
    finally:
        session.close()
    return path


def _messages(path: Path, topic: str) -> list:
    return [m for m in open_reader(path).messages() if m.topic == topic]


def test_the_channels_use_foxglove_schemas_for_3d_log_and_frames() -> None:
    assert FOXGLOVE == ["foxglove.FrameTransforms", "foxglove.Log", "foxglove.PoseInFrame",
                        "foxglove.SceneUpdate"]
    for topic in ("/scene", "/scene/force"):
        assert CHANNELS[topic][0] == "foxglove.SceneUpdate"
    assert CHANNELS["/log"][0] == "foxglove.Log"


def test_every_foxglove_message_matches_the_sdk_definitions(leap_recording: Path) -> None:
    defs = {name: sdk_schema(name) for name in FOXGLOVE}
    seen = dict.fromkeys(FOXGLOVE, 0)
    for m in open_reader(leap_recording).messages():
        name = CHANNELS[m.topic][0]
        if name in defs:
            full, table = defs[name]
            assert problems(m.payload, full, table, m.topic) == [], m.topic
            seen[name] += 1
    assert all(seen.values()), seen


def test_the_checker_catches_what_foxglove_would_not_read() -> None:
    full, table = sdk_schema("foxglove.Log")
    good = {"timestamp": {"sec": 1, "nsec": 2}, "level": 2, "message": "m", "name": "n",
            "file": "", "line": 0}
    assert problems(good, full, table) == []
    assert problems({**good, "level": "INFO"}, full, table) == [
        ".level: not an integer of its kind: 'INFO'"]
    assert problems({**good, "stamp": 1}, full, table) == [".stamp: no such field in .foxglove.Log"]
    assert problems({**good, "timestamp": 1.5}, full, table) == [
        ".timestamp: not a {sec, nsec} time: 1.5"]


def _compose(transforms: list[dict]) -> dict[str, np.ndarray]:
    """Every child frame's pose in ``base`` from one FrameTransforms message."""
    from console.kinematics.se3 import matrix_from_quat

    rel = {}
    for t in transforms:
        m = np.eye(4)
        r, p = t["rotation"], t["translation"]
        m[:3, :3] = matrix_from_quat(np.array([r["w"], r["x"], r["y"], r["z"]]))
        m[:3, 3] = (p["x"], p["y"], p["z"])
        rel[t["child_frame_id"]] = (t["parent_frame_id"], m)
    out = {"base": np.eye(4)}

    def pose(name: str) -> np.ndarray:
        if name not in out:
            parent, m = rel[name]
            out[name] = pose(parent) @ m
        return out[name]

    return {name: pose(name) for name in rel if _root(rel, name) == "base"}


def _root(rel: dict, name: str) -> str:
    while name in rel:
        name = rel[name][0]
    return name


def test_tf_holds_every_link_at_mujocos_pose_and_the_operator_frames(
        leap_recording: Path) -> None:
    from teleop_mujoco.scene import SCENE

    m = mujoco.MjModel.from_xml_path(str(SCENE))
    d = mujoco.MjData(m)
    base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base")
    links = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(m.nbody)
             if m.body_rootid[b] == base and b != base}
    assert len(links) == 9  # six arm links, the gripper, two fingers
    tfs = _messages(leap_recording, "/tf")
    assert len(tfs) == 50  # 50 Hz over 1 s
    joints = {m.log_time_ns: m.payload for m in _messages(leap_recording, "/robot/joint_states")}
    eef = {m.log_time_ns: m.payload for m in _messages(leap_recording, "/robot/eef")}
    for msg in tfs[::7]:
        transforms = msg.payload["transforms"]
        children = [t["child_frame_id"] for t in transforms]
        assert len(children) == len(set(children))
        # the Leap frames once a palm was seen
        assert set(children) - {"leap", "leap_hand"} == links | {"tool", "cylinder"}
        in_base = _compose(transforms)
        # independent: MuJoCo's forward kinematics at the recorded joints and fingers
        d.qpos[:6] = joints[msg.log_time_ns]["position"]
        slide = (0.085 - joints[msg.log_time_ns]["gripper"]) / 2
        for finger in ("left_finger", "right_finger"):
            d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, finger)]] = slide
        mujoco.mj_kinematics(m, d)
        for name in links:
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            got = in_base[name]
            # each finger as simulated; the reference slides both by half the opening
            tol = 1e-4 if name.endswith("finger") else 1e-9
            assert np.allclose(got[:3, 3], d.xpos[b], atol=tol), name
            assert np.allclose(got[:3, :3], d.xmat[b].reshape(3, 3), atol=1e-9), name
        p = eef[msg.log_time_ns]["pose"]["position"]
        assert np.allclose(in_base["tool"][:3, 3], [p["x"], p["y"], p["z"]], atol=1e-9)
    last = {t["child_frame_id"]: t["parent_frame_id"] for t in tfs[-1].payload["transforms"]}
    assert last["leap"] == "base" and last["leap_hand"] == "leap"


def test_the_scene_is_the_compiled_models_geometry_in_the_tf_frames(
        leap_recording: Path) -> None:
    scenes = _messages(leap_recording, "/scene")
    assert len(scenes) == 1  # not re-sent: the scene did not change
    update = scenes[0].payload
    assert update["deletions"] == [{"timestamp": {"sec": 0, "nsec": 0}, "type": 1, "id": ""}]
    frames = {t["child_frame_id"] for t in _messages(leap_recording, "/tf")[0].payload[
        "transforms"]} | {"base"}
    by_frame = {e["frame_id"]: e for e in update["entities"] if e["id"] != "scene/goals"}
    assert set(by_frame) <= frames and all(e["frame_locked"] for e in update["entities"])
    # pick-place compiles the table, the cylinder, the arm: count the geoms per frame
    from teleop_mujoco.scene import SCENE, compile_scene

    m, _ = compile_scene(mujoco, SCENE, frozenset({"cylinder"}))
    per_frame: dict[str, int] = {}
    for g in range(m.ngeom):
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g]))
        frame = "base" if m.geom_bodyid[g] == 0 or body == "base" else body
        per_frame[frame] = per_frame.get(frame, 0) + (1 if m.geom_type[g] != 3 else 3)
    for frame, n in per_frame.items():
        e = by_frame[frame]
        assert sum(len(e[k]) for k in ("cubes", "spheres", "cylinders", "triangles")) == n, frame
    assert by_frame["cylinder"]["cylinders"][0]["size"] == {"x": 0.04, "y": 0.04, "z": 0.08}
    goals = next(e for e in update["entities"] if e["id"] == "scene/goals")
    assert [t["text"] for t in goals["texts"]] == ["start", "goal"]


def _tick_state(force: list[float]) -> RobotState:
    eef = np.eye(4)
    eef[:3, 3] = (0.4, 0.0, 0.2)
    return RobotState(0, np.zeros(6), np.zeros(6), eef, np.zeros(6), None, np.array(force),
                      np.zeros(3), 0.085)


def test_the_force_arrow_points_along_the_force_coloured_by_gate_and_stop(
        tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    rec = Recorder(path, metadata={})
    hold = Command.hold()
    cases = [([0.0, 0.0, 0.1], Status.OK), ([0.0, 0.0, 30.0], Status.OK),
             ([0.0, -50.0, 0.0], Status.FORCE_GATED), ([-80.0, 0.0, 0.0], Status.FORCE_STOP)]
    for k, (force, code) in enumerate(cases):
        rec.log_tick(k * 2_000_000, hold, hold, code, _tick_state(force), None, True)
    rec.close()
    arrows = [m.payload["entities"][0]["arrows"] for m in _messages(path, "/scene/force")]
    assert arrows[0] == []  # under 0.5 N: none
    from console.kinematics.se3 import matrix_from_quat

    for (force, _), (a,), rgb in zip(cases[1:], arrows[1:], [(0.2, 0.8, 0.2), (1.0, 0.55, 0.0),
                                                            (0.9, 0.1, 0.1)], strict=True):
        o = a["pose"]["orientation"]
        x_axis = matrix_from_quat(np.array([o["w"], o["x"], o["y"], o["z"]]))[:, 0]
        f = np.array(force)
        assert np.allclose(x_axis, f / np.linalg.norm(f), atol=1e-12)
        assert a["pose"]["position"] == {"x": 0.4, "y": 0.0, "z": 0.2}
        assert a["shaft_length"] + a["head_length"] == pytest.approx(0.005 * np.linalg.norm(f))
        assert (a["color"]["r"], a["color"]["g"], a["color"]["b"]) == rgb


def test_log_and_mode_state_follow_the_events(leap_recording: Path) -> None:
    logs = _messages(leap_recording, "/log")
    events = _messages(leap_recording, "/trial/events")
    modes = _messages(leap_recording, "/mode")
    assert len(logs) == len(events) + len(modes) + len(_messages(leap_recording, "/safety"))
    texts = [m.payload["message"] for m in logs]
    assert "trial_start trial=1" in texts
    assert f"{modes[0].payload['event']}: {modes[0].payload['from']} → " \
           f"{modes[0].payload['to']}" in texts
    states = [m.payload for m in _messages(leap_recording, "/mode/state")]
    assert states[0] == {"mode": "STANDBY", "index": 0}
    assert [s["mode"] for s in states[1:]] == [m.payload["to"] for m in modes]


def test_the_layout_is_the_sdks_and_names_only_recorded_topics() -> None:
    import importlib.util

    file = ROOT / "docs" / "foxglove" / "teleop.json"
    spec = importlib.util.spec_from_file_location("make_layout", file.with_name("make_layout.py"))
    assert spec is not None and spec.loader is not None
    make = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make)
    assert file.read_text() == make.layout_json()  # foxglove-sdk's builder wrote it
    text = json.dumps(json.loads(file.read_text()))
    for topic in ("/scene", "/scene/force", "/log", "/mode/state", "/robot/force",
                  "/robot/joint_states"):
        assert f'"{topic}' in text or f"{topic}." in text, topic
    import re

    for topic in set(re.findall(r'(/[a-z_]+(?:/[a-z_]+)*)\.', text)):
        assert topic in CHANNELS, topic
    assert "40" in text and "70" in text  # the gate and stop lines
    assert "docs/foxglove/teleop.json" in (ROOT / "README.md").read_text()


def test_the_contract_check_names_a_bad_frame_tree_and_an_unknown_shape_frame() -> None:
    from teleop_basic.point import PointBackend

    from console.testing import check_frames_and_scene
    from console.types import Shape

    class Orphan(PointBackend):
        name = "orphan"

        def frames(self, state):
            return {"hand": ("wrist", np.eye(4))}

    class Elsewhere(PointBackend):
        name = "elsewhere"

        def scene(self):
            return (Shape("ball", "moon", "sphere", np.eye(4), (0.1, 0.1, 0.1)),)

    for cls, why in ((Orphan, "'hand' hangs from 'wrist'"), (Elsewhere, "frame 'moon'")):
        backend = cls()
        backend.open()
        state = backend.home(__import__("console").TaskSetup())
        with pytest.raises(AssertionError, match=why):
            check_frames_and_scene(backend, state)
    plain = PointBackend()
    plain.open()
    check_frames_and_scene(plain, plain.home(__import__("console").TaskSetup()))


def test_mujocos_body_poses_and_pinocchios_forward_kinematics_agree() -> None:
    import dataclasses

    from teleop_mujoco.backend import MujocoBackend

    from console.types import TaskSetup

    backend = MujocoBackend()
    backend.open()
    backend.home(TaskSetup())
    for _ in range(100):
        backend.send(Command(np.array([0.0, 0.0, 0.5, 0.05, -0.05, 0.02]), 1.0))
        backend.step(0.002)
    state = backend.state()
    simulated = backend.frames(state)  # this step's MuJoCo poses
    computed = backend.frames(dataclasses.replace(state))  # Pinocchio at state.q
    assert list(simulated) == list(computed) and len(simulated) == 10
    for name, (parent, pose) in simulated.items():
        assert computed[name][0] == parent
        tol = 2e-4 if name.endswith("finger") else 1e-9
        assert np.allclose(pose, computed[name][1], atol=tol), name


def test_the_force_arrow_is_red_over_the_stop_whatever_code_the_governor_shows(
        tmp_path: Path) -> None:
    """An e-stop (a code more severe than FORCE_STOP) with 80 N at the TCP: the arrow is red
    by the session's own stop (70 N), orange over its gate (40 N)."""
    import json

    path = tmp_path / "e.mcap"
    profile = json.dumps({"safety": {"f_threshold_n": 40.0, "f_max_n": 70.0}})
    rec = Recorder(path, metadata={"effective_profile": profile})
    hold = Command.hold()
    for k, force in enumerate(([80.0, 0.0, 0.0], [0.0, 45.0, 0.0], [0.0, 0.0, 10.0])):
        rec.log_tick(k * 2_000_000, hold, hold, Status.ESTOP, _tick_state(force), None, True)
    rec.close()
    colors = [(a["color"]["r"], a["color"]["g"], a["color"]["b"])
              for m in _messages(path, "/scene/force") for a in m.payload["entities"][0]["arrows"]]
    assert colors == [(0.9, 0.1, 0.1), (1.0, 0.55, 0.0), (0.2, 0.8, 0.2)]



SLOW_SCENE = '''
import time
from teleop_basic.point import PointBackend
from console import hookimpl

class SlowScene(PointBackend):
    name = "slow-scene"
    description = "the point backend; its first scene() takes 0.4 s (a loaded host's)"
    _slow = True

    def scene(self):
        if self._slow:
            self._slow = False
            time.sleep(0.4)
        return super().scene()

@hookimpl
def register_robot_backends(register):
    register(SlowScene)
'''


def test_a_slow_first_scene_while_the_session_opens_is_no_hang(tmp_path: Path) -> None:
    """The scene is recorded while the session opens, before any tick: a first ``scene()``
    past ``plugin_timeout_s`` there latches nothing (a hang is judged in the loop)."""
    from console.engine import Session
    from console.profiles import load_profile

    (tmp_path / "slow_scene.py").write_text(SLOW_SCENE)
    profile = load_profile("demo-point", overrides=['backend.plugin="slow-scene"'],
                           plugins_dir=tmp_path)
    session = Session(profile, plugins_dir=tmp_path, realtime=True, record=tmp_path / "s.mcap")
    session.open()
    try:
        assert not session.governor.latched, session.governor.reasons
    finally:
        session.close()
    assert _messages(tmp_path / "s.mcap", "/scene")
