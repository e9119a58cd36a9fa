"""The bundled MJCF scene and its binding: compile it with a task's objects, find and check
every id and address the backends use (pure MuJoCo model queries; no physics stepping)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from console import PluginError, Shape, matrix_from_quat

SCENE = Path(__file__).resolve().parent / "assets" / "scene.xml"
"""The bundled MJCF scene (package data)."""

ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
TCP_SITE = "tcp"
FINGERS = ("left_finger", "right_finger")
FREE_OBJECTS = ("cylinder", "peg")
FIXTURES = ("hole",)


def scene_path(opt: str) -> Path:
    """The MJCF file of the backend option ``scene`` (empty: the bundled one)."""
    problem = scene_problem(opt)
    if problem:
        raise PluginError(f"backend scene {problem}")
    return Path(opt).expanduser() if opt else SCENE


def scene_problem(opt: str) -> str:
    """Why ``opt`` (the ``scene`` option) is not a readable MJCF file ("" when it is); the
    file is parsed as XML, not compiled."""
    path = Path(opt).expanduser() if opt else SCENE
    if not path.is_file():
        return f"{str(path)!r}: no such MJCF file" + (" (a directory)" if path.is_dir() else "")
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError, UnicodeDecodeError) as exc:
        return f"{str(path)!r} is not an MJCF file (not XML: {exc})"
    if root.tag != "mujoco":
        return f"{str(path)!r} is not an MJCF file (its root element is <{root.tag}>, not " \
               f"<mujoco>)"
    return ""


def home_qpos(path: Path) -> np.ndarray:
    """The arm's home posture (rad): the MJCF ``<numeric name="home_q">``, read without MuJoCo."""
    root = ET.parse(path).getroot()
    for num in root.iter("numeric"):
        if num.get("name") == "home_q":
            values = np.array([float(x) for x in num.get("data", "").split()])
            if values.shape == (len(ARM_JOINTS),) and np.all(np.isfinite(values)):
                return values
            break
    raise PluginError(f"{path}: needs <custom><numeric name=\"home_q\" data=...> with the "
                      f"{len(ARM_JOINTS)} arm joint angles")


@dataclass(frozen=True)
class SceneLayout:
    """Where the backend finds things in one compiled model.

    Attributes:
        arm_act: actuator ids of the arm joints (0..5). kv_kp: their servos' kv / kp (s).
        fingers_q: qpos addresses of the two finger joints (right follows left).
        finger_act: the fingers' actuator ids (6, 7).
        tcp, ft, imu: site ids; gripper_body: the gripper subtree's root body.
        sensor_slice: sensordata of F/T force, torque and the grip accelerometer (9 values).
        bodies: task object name -> ``{"qadr", "vadr"}`` (free bodies) or ``{"mocap"}``.
        built: the task objects compiled in.
    """

    arm_act: np.ndarray
    kv_kp: np.ndarray
    fingers_q: np.ndarray
    finger_act: np.ndarray
    tcp: int
    ft: int
    imu: int
    gripper_body: int
    sensor_slice: slice
    bodies: dict[str, dict[str, Any]]
    built: frozenset[str]


def compile_scene(mujoco: Any, path: Path, objects: frozenset[str] | None
                  ) -> tuple[Any, SceneLayout]:
    """Compile ``path`` with only ``objects`` of its task objects (None: all of them, which
    must all be there), MuJoCo's automatic reset disabled, and check its layout.

    Raises:
        PluginError: the file does not compile, or lacks or misorders what the backend needs.
    """
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        for name in (*FREE_OBJECTS, *FIXTURES):
            body = spec.body(name) if objects is not None and name not in objects else None
            if body is not None:
                spec.delete(body)  # not in this task: not in the simulation at all
        m = spec.compile()
    except ValueError as exc:
        raise PluginError(f"backend mujoco: {path}: {exc}") from exc
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    return m, _layout(mujoco, m, path, objects)


def _layout(mujoco: Any, m: Any, path: Path, objects: frozenset[str] | None) -> SceneLayout:
    obj = mujoco.mjtObj

    def ids(kind: Any, names: tuple[str, ...]) -> np.ndarray:
        return np.array([mujoco.mj_name2id(m, kind, n) for n in names])

    jq = m.jnt_qposadr[ids(obj.mjOBJ_JOINT, ARM_JOINTS)]
    jv = m.jnt_dofadr[ids(obj.mjOBJ_JOINT, ARM_JOINTS)]
    if list(jq) != list(range(6)) or list(jv) != list(range(6)) or np.any(
            m.opt.gravity[:2] != 0):
        raise PluginError(f"backend mujoco: {path}: the arm joints must come first "
                          "(qpos and dofs 0..5) and gravity must point along -z")
    arm_act = ids(obj.mjOBJ_ACTUATOR, ARM_JOINTS)
    kv_kp = -m.actuator_biasprm[arm_act, 2] / m.actuator_gainprm[arm_act, 0]
    fingers_q = m.jnt_qposadr[ids(obj.mjOBJ_JOINT, FINGERS)]
    finger_act = ids(obj.mjOBJ_ACTUATOR, FINGERS)
    if list(arm_act) != list(range(6)) or list(finger_act) != [6, 7]:
        raise PluginError(f"backend mujoco: {path}: actuators must be the six arm "
                          "joints, then left_finger, right_finger")
    tcp = mujoco.mj_name2id(m, obj.mjOBJ_SITE, TCP_SITE)
    ft = mujoco.mj_name2id(m, obj.mjOBJ_SITE, "ft")
    gripper_body = mujoco.mj_name2id(m, obj.mjOBJ_BODY, "gripper")
    ft_force = m.sensor_adr[mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, "ft_force")]
    ft_torque = m.sensor_adr[mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, "ft_torque")]
    if ft_torque != ft_force + 3:
        raise PluginError(f"backend mujoco: {path}: sensor ft_torque must follow ft_force")
    acc = mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, "grip_acc")
    imu = mujoco.mj_name2id(m, obj.mjOBJ_SITE, "grip_imu")
    if acc < 0 or imu < 0:
        raise PluginError(f"backend mujoco: {path} lacks the grip_acc accelerometer")
    if m.sensor_adr[acc] != ft_force + 6 or not np.allclose(
            m.site_quat[imu], m.site_quat[ft]) or m.site_bodyid[imu] != m.site_bodyid[ft]:
        raise PluginError(f"backend mujoco: {path}: grip_acc must follow ft_torque and "
                          "its site share the ft site's body and orientation")
    if min(tcp, ft, gripper_body) < 0:
        raise PluginError(f"backend mujoco: {path} lacks the tcp/ft sites or the "
                          "gripper body")
    if int(fingers_q[1]) != int(fingers_q[0]) + 1:
        raise PluginError(f"backend mujoco: {path}: the right_finger joint must "
                          "follow left_finger in qpos")
    built = frozenset((*FREE_OBJECTS, *FIXTURES) if objects is None else objects)
    bodies: dict[str, dict[str, Any]] = {}
    for name in (*FREE_OBJECTS, *FIXTURES):
        if name not in built:
            continue
        b = mujoco.mj_name2id(m, obj.mjOBJ_BODY, name)
        if b < 0:
            raise PluginError(f"backend mujoco: {path} has no body {name!r}")
        if name in FREE_OBJECTS:
            jnt = m.body_jntadr[b]
            bodies[name] = {"qadr": m.jnt_qposadr[jnt], "vadr": m.jnt_dofadr[jnt]}
        else:
            bodies[name] = {"mocap": m.body_mocapid[b]}
    return SceneLayout(arm_act, kv_kp, fingers_q, finger_act, tcp, ft, imu, gripper_body,
                       slice(int(ft_force), int(ft_force) + 9), bodies, built)


def finger_axes(path: Path) -> dict[str, np.ndarray]:
    """Each finger's slide axis in its body frame (MJCF ``<joint type="slide" axis>``),
    read without MuJoCo."""
    root = ET.parse(path).getroot()
    axes = {}
    for j in root.iter("joint"):
        if j.get("name") in FINGERS and j.get("type") == "slide":
            axes[j.get("name", "")] = np.array([float(x) for x in j.get("axis", "0 0 1").split()])
    return axes


def link_table(pin: Any, model: Any, path: Path) -> tuple[tuple[int, str, str], ...]:
    """(Pinocchio frame id, body name, parent body name) of every body of the arm model
    (built from the MJCF at ``path``), parents first, the parents from the MJCF's body
    nesting; the MJCF's ``base`` body is ``B`` itself (at the world origin) and is left
    out, its children hang from ``"base"``."""
    parents: dict[str, str] = {}

    def walk(elem: Any, parent: str) -> None:
        for child in elem.findall("body"):
            name = child.get("name", "")
            parents[name] = parent
            walk(child, name)

    world = ET.parse(path).getroot().find("worldbody")
    if world is not None:
        walk(world, "base")
    out = []
    for i, f in enumerate(model.frames):
        if f.type == pin.FrameType.BODY and f.name in parents and f.name != "base":
            out.append((i, f.name, parents[f.name]))
    return tuple(out)


_KINDS = {0: "box", 2: "sphere", 3: "capsule", 4: "sphere", 5: "cylinder", 6: "box",
          7: "mesh"}
"""mjtGeom -> Shape kind (0 plane: a thin box; 4 ellipsoid: a sphere of its extents)."""


def scene_shapes(mujoco: Any, m: Any) -> tuple[Shape, ...]:
    """The compiled model's geoms as ``console.Shape`` values, each in its body's frame:
    the world's in ``base``, a task object's in the object's frame (its body name), an
    arm link's in the link's. Sizes from MuJoCo's half-sizes; a mesh's vertices and
    faces as compiled."""
    shapes = []
    for g in range(m.ngeom):
        kind = _KINDS.get(int(m.geom_type[g]))
        if kind is None:
            continue
        body = int(m.geom_bodyid[g])
        bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) or ""
        frame = "base" if body == 0 or bname == "base" else bname
        pose = np.eye(4)
        pose[:3, :3] = matrix_from_quat(m.geom_quat[g])
        pose[:3, 3] = m.geom_pos[g]
        s = m.geom_size[g]
        size = {"box": (2 * s[0], 2 * s[1], 2 * s[2] if m.geom_type[g] else 0.001),
                "sphere": (2 * s[0], 2 * s[1 if m.geom_type[g] == 4 else 0],
                           2 * s[2 if m.geom_type[g] == 4 else 0]),
                "capsule": (2 * s[0], 2 * s[0], 2 * s[1]),
                "cylinder": (2 * s[0], 2 * s[0], 2 * s[1]), "mesh": (0.0, 0.0, 0.0)}[kind]
        verts = faces = None
        if kind == "mesh":
            k = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k])
            f0, nf = int(m.mesh_faceadr[k]), int(m.mesh_facenum[k])
            verts, faces = m.mesh_vert[v0:v0 + nv].copy(), m.mesh_face[f0:f0 + nf].copy()
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        rgba = tuple(float(min(max(c, 0.0), 1.0)) for c in m.geom_rgba[g])
        shapes.append(Shape(name, frame, kind, pose, tuple(float(x) for x in size),
                            rgba, verts, faces))
    return tuple(shapes)
