"""Robot backends ``mujoco`` (physics) and ``kinematic`` (no physics) for the UR5e-class scene.

Both drive the same arm: the governed TCP twist ``[ω, v]`` (in ``B``) goes through the
differential IK of ``console.ik`` on a Pinocchio model built from ``assets/scene.xml``,
giving joint velocities ``q̇``; the joint reference integrates them,
``q_ref ← q_ref + q̇ dt``. The ``kinematic`` backend *is* that reference (the arm follows
it exactly, no contacts, no objects). The ``mujoco`` backend sends it to the joint PD
servos of the simulated arm (``ctrl = q_ref + (kv/kp) q̇``, see the MJCF) and steps the
physics (2 ms steps; ``ceil(dt / 2 ms)`` equal substeps per engine period), so contact
forces come from a stiff position-controlled robot pressing on real geometry, as with a
UR in servo mode. While the command is a zero twist (a hold or a governor stop) the
reference settles on the measured joints (50 ms), so a stopped arm holds where it is and
lets go of the preload of a contact it was pushed into.

Reported ``RobotState`` (``mujoco``):
    q, qd: measured arm joints (rad, rad/s); eef: TCP site pose in ``B``; jacobian: the TCP
    site Jacobian at the measured q (``mj_jacSite``, rows ``[ω, v]``); force/torque: the
    wrench the environment exerts on the tool, in ``B``, about the F/T site at the flange,
    the gripper's weight and inertia compensated (``teleop_mujoco.wrench``);
    gripper: opening between the pads (m, 0.085 open); objects: poses of the current
    task's objects (``cylinder``, ``peg``: free bodies; ``hole``: the fixture; the scene's
    others are compiled out of the simulation);
    contacts: the contact classes touching this step (``teleop_mujoco.contacts``), as
    sorted pairs from ``("robot", "object", "table", "fixture")`` in that order, e.g.
    ``("robot", "object")``, ``("object", "table")``, ``("robot", "table")``,
    ``("object", "fixture")``.

Faults: a non-finite command, a non-finite state, or any new MuJoCo warning (bad qacc /
qpos / qvel / ctrl, contact or constraint buffer full) restore the last good physics
state, set ``RobotState.fault`` on the state right after (the governor latches
PLUGIN_FAULT from it), and hold the arm: non-zero twists are ignored until a zero twist
arrives (the governor's stop). MuJoCo's own automatic reset is disabled, so nothing ever
jumps silently. Every fault is kept in ``faults`` (time, message) for the record.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from console import (
    Command,
    DeviceError,
    Limits,
    Option,
    PluginError,
    RobotBackend,
    RobotState,
    TaskSetup,
    require,
)
from teleop_mujoco.contacts import CLASSES, ContactClassifier, geom_classes
from teleop_mujoco.scene import (
    ARM_JOINTS,
    FIXTURES,
    FREE_OBJECTS,
    SCENE,
    TCP_SITE,
    compile_scene,
    finger_axes,
    home_qpos,
    link_table,
    scene_path,
    scene_problem,
    scene_shapes,
)
from teleop_mujoco.wrench import environment_wrench

__all__ = ["ARM_JOINTS", "CLASSES", "FIXTURES", "FREE_OBJECTS", "SCENE", "TCP_SITE",
           "KinematicBackend", "MujocoBackend", "home_qpos", "scene_problem"]

FINGER_STROKE_M = 0.0425
"""Travel of each finger (m); the gripper opening is ``0.085 − s_left − s_right``."""
OPENING_MAX_M = 2 * FINGER_STROKE_M
PHYSICS_DT_S = 0.002
"""Longest physics step (s): the scene's timestep."""
HOLD_TAU_S = 0.05
"""Time constant with which a holding (zero-twist) arm's reference settles on its
measured joints (s)."""
CONTACT_SETS_KEPT = 4096
"""Contacting-geom lists remembered with their class pairs (then forgotten, and relearnt)."""

COMMON_OPTIONS = (
    Option("scene", "str", "", "MJCF scene file; empty = the bundled assets/scene.xml"),
    Option("ik_margin_rad", "float", 0.05, "IK keeps joints this far inside their limits (rad)",
           min=0.0, max=0.5),
    Option("sigma_eps", "float", 0.04, "singular value where IK damping starts", min=1e-4,
           max=1.0),
    Option("lambda_max", "float", 0.04, "IK damping at a singularity", min=0.0, max=1.0),
    Option("posture_gain", "float", 0.5, "null-space pull toward the home posture (1/s)",
           min=0.0, max=10.0),
    Option("gripper_speed", "float", 0.1, "finger speed (m/s per finger)", min=0.001, max=1.0),
    Option("workspace_min", "floats", [0.15, -0.55, 0.01], "TCP workspace box, low corner in B "
           "(m)", length=3),
    Option("workspace_max", "floats", [0.85, 0.55, 0.70], "TCP workspace box, high corner in B "
           "(m)", length=3),
)


class _ArmBackend(RobotBackend):
    """IK, joint reference and limits shared by the two backends."""

    options = COMMON_OPTIONS

    @classmethod
    def validate(cls, options: Any) -> list[str]:
        """The scene is an MJCF file; the workspace box is not empty on any axis."""
        problems = []
        scene = scene_problem(options["scene"])
        if scene:
            problems.append(f"scene: {scene}")
        low, high = options["workspace_min"], options["workspace_max"]
        if not all(a < b for a, b in zip(low, high, strict=True)):
            problems.append(f"workspace_min: {list(low)} must be below workspace_max "
                            f"{list(high)} on every axis (m)")
        return problems

    def __init__(self, options: dict[str, Any] | None = None, context: Any = None) -> None:
        super().__init__(options, context)
        self._loaded = False
        self._twist, self._moving = np.zeros(6), False
        self._grip_goal = 0.0  # finger travel goal (m)
        self._hold = False
        self._fault = ""
        self.faults: list[tuple[int, str]] = []
        self.t_ns = 0
        self._state: RobotState | None = None

    # ---------------------------------------------------------------- loading
    def _load(self) -> None:
        if self._loaded:
            return
        from console import ArmKinematics, IKParams, ik_step

        self._ik_step = ik_step
        self.scene_file = scene_path(self.opts["scene"])
        try:
            self.kin = ArmKinematics.from_mjcf(self.scene_file, ARM_JOINTS, TCP_SITE)
            self._probe = ArmKinematics(self.kin.model, TCP_SITE)
        except (ValueError, RuntimeError) as exc:  # RuntimeError: Pinocchio's MJCF parser
            raise PluginError(f"backend {self.name}: {exc}") from exc
        self.q_home = home_qpos(self.scene_file)
        self.qd_max = np.full(len(ARM_JOINTS), math.pi)
        wmin = np.asarray(self.opts["workspace_min"], float)
        wmax = np.asarray(self.opts["workspace_max"], float)
        if not np.all(wmin < wmax):
            raise PluginError(f"backend {self.name}: workspace_min {list(wmin)} must be below "
                              f"workspace_max {list(wmax)} on every axis")
        self._limits = Limits(self.kin.q_min.copy(), self.kin.q_max.copy(), self.qd_max.copy(),
                              wmin, wmax)
        self.ik_params = IKParams(self.kin.q_min, self.kin.q_max, self.qd_max,
                                  margin=float(self.opts["ik_margin_rad"]),
                                  sigma_eps=float(self.opts["sigma_eps"]),
                                  lambda_max=float(self.opts["lambda_max"]),
                                  posture=self.q_home.copy(),
                                  posture_gain=float(self.opts["posture_gain"]))
        self.q_ref = self.q_home.copy()
        import pinocchio as pin

        self._pin = pin
        self._links = link_table(pin, self.kin.model, self.scene_file)
        self._link_data = self.kin.model.createData()
        self._finger_axes = finger_axes(self.scene_file)
        self._load_physics()
        self._loaded = True

    def _load_physics(self) -> None:
        """Backend-specific loading (after the arm model)."""

    def open(self) -> None:
        """Load the scene and the arm model and go home (idempotent)."""
        if not self._loaded:
            self._load()
            self.home(TaskSetup())

    def close(self) -> None:
        """Nothing to release (idempotent)."""

    def limits(self) -> Limits:
        """Joint limits from the MJCF, π rad/s, and the TCP workspace box."""
        self._load()
        return self._limits

    def frames(self, state: RobotState) -> dict[str, tuple[str, np.ndarray]]:
        """Every body of the arm and gripper at ``state.q`` (Pinocchio forward kinematics
        on the MJCF's model: shoulder_link ... wrist_3_link, gripper, the fingers slid
        open to ``state.gripper``) and the tool (``state.eef``) on the gripper."""
        self._load()
        q = np.asarray(state.q, dtype=float)
        if q.shape != (len(ARM_JOINTS),) or not np.all(np.isfinite(q)):
            return {}
        model, data = self.kin.model, self._link_data
        self._pin.framesForwardKinematics(model, data, q)
        slide = max(OPENING_MAX_M - float(state.gripper), 0.0) / 2  # each finger's travel
        out: dict[str, tuple[str, np.ndarray]] = {}
        for fid, name, parent in self._links:
            pose = data.oMf[fid].homogeneous.copy()
            axis = self._finger_axes.get(name)
            if axis is not None:  # compiled open (slide 0): move it along its axis
                pose[:3, 3] += pose[:3, :3] @ (axis * slide)
            out[name] = (parent, pose)
        out["tool"] = ("gripper", np.asarray(state.eef, dtype=float))
        return out

    def jacobian(self, q: np.ndarray) -> np.ndarray | None:
        """TCP Jacobian (6×6, ``[ω, v]`` in ``B``) at ``q``, from the Pinocchio model."""
        self._load()
        q = np.asarray(q, float)
        if q.shape != (len(ARM_JOINTS),) or not np.all(np.isfinite(q)):
            return None
        return self._probe.jacobian(q)

    # ---------------------------------------------------------------- commands
    def send(self, command: Command) -> None:
        """Take the governed command; a non-finite one is a fault and the arm holds."""
        twist = np.asarray(command.twist, dtype=float)
        grip = command.gripper
        values = twist.tolist() if twist.shape == (6,) else [math.nan]
        if not math.isfinite(sum(values)):
            self._raise_fault("non-finite or malformed command twist")
            return
        if grip is not None and not math.isfinite(grip):
            self._raise_fault("non-finite gripper command")
            return
        moving = any(values)
        if self._hold:
            if moving:
                twist, moving = np.zeros(6), False
            else:
                self._hold = False
        self._twist, self._moving = twist, moving
        if grip is not None:
            self._grip_goal = min(max(float(grip), 0.0), 1.0) * FINGER_STROKE_M

    def hold(self) -> None:
        """Zero twist now (any thread): the next physics substep holds the arm where it is
        (the reference settles on the measured joints); non-zero twists are ignored until a
        zero one arrives."""
        self._hold = True
        self._twist, self._moving = np.zeros(6), False

    def _raise_fault(self, message: str) -> None:
        self._fault = message
        self.faults.append((self.t_ns, message))
        self.hold()

    def _ik(self, dt: float) -> np.ndarray:
        """Joint velocities for the current twist at the reference (rad/s); none while held
        (checked here, where the twist is used: a ``send`` under way in the loop's thread
        may write its twist after the watchdog's ``hold``)."""
        if not self._moving or self._hold:
            return np.zeros(len(ARM_JOINTS))  # the posture task never moves a still robot
        jac = self.kin.jacobian(self.q_ref)
        try:
            qd, _ = self._ik_step(jac, self._twist, self.q_ref, dt, self.ik_params)
        except ValueError as exc:  # a non-finite reference or Jacobian
            return np.full(len(ARM_JOINTS), np.nan) if "finite" in str(exc) else np.zeros(
                len(ARM_JOINTS))
        return qd


class MujocoBackend(_ArmBackend):
    """UR5e-class arm, 2F-85-class gripper and wrist F/T sensor in MuJoCo (2 ms steps)."""

    name = "mujoco"
    description = "MuJoCo UR5e-class arm with gripper, F/T sensor, table and task fixtures"

    def _load_physics(self) -> None:
        self._mj = require("mujoco", "teleop-console[mujoco]")
        self._shapes: tuple[Any, tuple] | None = None  # (the model, its shapes)
        self._build(None)
        self._scene_objects = tuple(self._bodies)

    def _build(self, objects: frozenset[str] | None) -> None:
        """Compile the scene with only ``objects`` of its task objects (None: all of them,
        which must all be there) and make every id, address and view the tick uses."""
        mujoco = self._mj
        m, lay = compile_scene(mujoco, self.scene_file, objects)
        self.model = m
        self.data = mujoco.MjData(m)
        self._arm_act, self._kv_kp, self._finger_act = lay.arm_act, lay.kv_kp, lay.finger_act
        self._jq = np.arange(len(ARM_JOINTS))  # the layout check puts the arm first
        self._tcp, self._ft, self._gripper_body = lay.tcp, lay.ft, lay.gripper_body
        self._classifier = ContactClassifier(geom_classes(mujoco, m))
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) for _, name, _ in self._links]
        self._body_ids = np.array(ids if min(ids, default=-1) >= 0 else [], dtype=np.intp)
        # the task objects in the simulation: free bodies and the mocap fixture
        self._built, self._bodies = lay.built, lay.bodies
        # name, its pose's view into qpos (free bodies) or its mocap id (fixtures)
        self._object_reads: tuple[tuple[str, np.ndarray | None, int], ...] = ()
        # the last good positions and activations (a fault restores them at rest)
        self._good_qpos = np.zeros(m.nq)
        self._good_act = np.zeros(m.na) if m.na else None
        self._jac_full = np.zeros((6, m.nv))  # rows [ω, v]
        self._jac_rows = (self._jac_full[3:], self._jac_full[:3])  # mj_jacSite's jacp, jacr
        f_left = int(lay.fingers_q[0])
        d = self.data  # views into MjData, made once (each attribute access makes a new one)
        self._finger_q = d.qpos[f_left:f_left + 2]
        self._warn_view = d.warning.number
        self._qpos, self._ctrl = d.qpos, d.ctrl
        self._q_arm, self._qd_arm = d.qpos[:6], d.qvel[:6]
        self._jac_arm = self._jac_full[:, :6]
        self._tcp_pos, self._tcp_rot = d.site_xpos[self._tcp], d.site_xmat[self._tcp].reshape(3, 3)
        self._ft_pos, self._ft_rot_t = d.site_xpos[self._ft], d.site_xmat[self._ft].reshape(3, 3).T
        self._eef_base = np.eye(4)
        self._ft_read = d.sensordata[lay.sensor_slice].reshape(3, 3)
        self._grip_com = d.subtree_com[self._gripper_body]
        self._note_warnings()
        self._grip_ref = 0.0
        self.m_grip = float(m.body_subtreemass[self._gripper_body])
        self._dt = self._h = m.opt.timestep
        self._substeps = 1

    def frames(self, state: RobotState) -> dict[str, tuple[str, np.ndarray]]:
        """As ``_ArmBackend.frames``; for the state after the last step (what the engine
        asks), MuJoCo's own body poses of that step (fingers as measured; ≈5 µs)."""
        tool = ("gripper", np.asarray(state.eef, dtype=np.float64))
        if state is not self._state or not self._body_ids.size:
            return super().frames(state)
        d = self.data
        poses = np.zeros((len(self._body_ids), 4, 4))
        poses[:, :3, :3] = d.xmat[self._body_ids].reshape(-1, 3, 3)
        poses[:, :3, 3] = d.xpos[self._body_ids]
        poses[:, 3, 3] = 1.0
        out = {name: (parent, pose) for (_, name, parent), pose in zip(
            self._links, poses, strict=True)}
        out["tool"] = tool
        return out

    def scene(self) -> tuple:
        """The compiled scene's geoms (table, the task's objects, arm and gripper)."""
        self._load()
        if self._shapes is None or self._shapes[0] is not self.model:
            self._shapes = (self.model, scene_shapes(self._mj, self.model))
        return self._shapes[1]

    def capabilities(self) -> frozenset[str]:
        """Arm, physics, gripper and force sensing."""
        return frozenset({"arm", "physics", "gripper", "force"})

    def open_viewer(self):
        """MuJoCo's passive viewer on this simulation (the engine syncs it ~30 Hz).

        Raises:
            DeviceError: there is no display to open it on.
        """
        import os

        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise DeviceError("no display (DISPLAY is not set): MuJoCo's viewer needs one; "
                              "the console runs without it")
        import mujoco.viewer

        try:
            return mujoco.viewer.launch_passive(self.model, self.data)
        except Exception as exc:  # a display that does not work is the same fault
            raise DeviceError(f"MuJoCo's viewer did not open: {exc}") from None

    def home(self, setup: TaskSetup) -> RobotState:
        """Reset to the home posture and place the setup's objects.

        The scene's other task objects are left out of the simulation (compiled without
        them, when the setup's objects change): they would cost every step without ever
        taking part. A viewer opened earlier keeps showing the model it was opened on.

        Raises:
            PluginError: an object name the scene does not have, or a bad pose.
        """
        self._load()
        unknown = sorted(set(setup.objects) - set(self._scene_objects))
        if unknown:
            raise PluginError(f"backend mujoco: unknown task objects {unknown}; the scene has "
                              f"{', '.join(self._scene_objects)}")
        poses = {name: np.asarray(pose, float) for name, pose in setup.objects.items()}
        for name, pose in poses.items():
            if pose.shape != (7,) or not np.all(np.isfinite(pose)) or abs(
                    np.linalg.norm(pose[3:]) - 1.0) > 1e-3:
                raise PluginError(f"backend mujoco: object {name!r} pose must be 7 finite "
                                  "numbers [x, y, z, qw, qx, qy, qz] with a unit quaternion")
        if frozenset(poses) != self._built:
            self._build(frozenset(poses))
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        d.qpos[self._jq] = self.q_home
        for name, e in self._bodies.items():
            pose = poses[name]
            if "qadr" in e:
                d.qpos[e["qadr"]:e["qadr"] + 7] = pose
                d.qvel[e["vadr"]:e["vadr"] + 6] = 0.0
            else:
                d.mocap_pos[e["mocap"]] = pose[:3]
                d.mocap_quat[e["mocap"]] = pose[3:]
        self._object_reads = tuple(
            (n, d.qpos[e["qadr"]:e["qadr"] + 7] if "qadr" in e else None,
             int(e.get("mocap", -1)))
            for n, e in self._bodies.items())
        self.q_ref = d.qpos[self._jq].copy()
        d.ctrl[self._arm_act] = self.q_ref
        d.ctrl[self._finger_act] = 0.0
        self._grip_goal = self._grip_ref = 0.0
        self._twist, self._moving = np.zeros(6), False
        self._hold = False
        self._fault = ""
        mj.mj_forward(m, d)
        self._save_good()
        self._note_warnings()
        self.t_ns = 0
        self._state = None
        return self.state()

    def _note_warnings(self) -> None:
        """Remember MuJoCo's warning counters (a change after a step is a fault)."""
        self._warn_counts = self._warn_view.copy()
        self._warn_total = int(self._warn_counts.sum())

    def _save_good(self) -> None:
        self._good_qpos[:] = self._qpos
        if self._good_act is not None:
            self._good_act[:] = self.data.act

    def step(self, dt: float) -> None:
        """Advance ``dt``: ``ceil(dt / 2 ms)`` equal physics steps (one at the 2 ms period)."""
        if not self._loaded:
            self._load()
        mj, m, d = self._mj, self.model, self.data
        if not (dt > 0 and math.isfinite(dt)):
            self._raise_fault(f"step dt must be a positive number of seconds, got {dt!r}")
            self._state = None
            return
        if dt != self._dt:  # whole physics steps of at most PHYSICS_DT_S per engine period
            self._dt = dt
            self._substeps = max(1, math.ceil(dt / PHYSICS_DT_S - 1e-9))
            m.opt.timestep = self._h = dt / self._substeps
        n, h = self._substeps, self._h
        fault = ""
        ctrl_view = self._ctrl
        grip_step = self.opts["gripper_speed"] * h
        for _ in range(n):
            if self._moving and not self._hold:
                qd = self._ik(h)
                q_ref = self.q_ref + qd * h
                ctrl = q_ref + self._kv_kp * qd
                if not math.isfinite(sum(ctrl.tolist())):
                    fault = fault or "non-finite joint control (IK)"
                    break
                self.q_ref = q_ref
            else:
                # holding: the reference settles on the measured joints (time constant
                # HOLD_TAU_S), so a stopped arm holds where it is and releases the preload
                # of a contact it was driven into, instead of pushing on toward where it
                # was told to be
                self.q_ref = ctrl = self.q_ref + (h / HOLD_TAU_S) * (self._q_arm - self.q_ref)
            g = self._grip_ref
            self._grip_ref = g + min(max(self._grip_goal - g, -grip_step), grip_step)
            ctrl_view[:6] = ctrl
            ctrl_view[6:8] = self._grip_ref
            # mj_step split in two (equivalent): the second half integrates with this
            # control, the first computes positions, contacts and sensors for the new state
            mj.mj_step2(m, d)
            mj.mj_step1(m, d)
            # MuJoCo's own checks (mj_checkPos / checkVel / checkAcc) count a non-finite or
            # huge qpos, qvel or qacc as a warning, so the counters cover a NaN state too
            if sum(self._warn_view.tolist()) != self._warn_total:
                counts = self._warn_view
                names = [mj.mjtWarning(i).name for i in range(len(counts))
                         if counts[i] != self._warn_counts[i]]
                self._note_warnings()
                fault = f"MuJoCo {', '.join(names)} at t = {d.time:.3f} s"
                break
            self._save_good()
        if fault:
            self._recover_physics()
            self._raise_fault(fault)
        self.t_ns += int(round(n * h * 1e9))
        self._state = None

    def _recover_physics(self) -> None:
        """Restore the last good state at rest and hold the reference there."""
        mj, m, d = self._mj, self.model, self.data
        t = d.time
        np.copyto(d.qpos, self._good_qpos)
        d.qvel[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        if self._good_act is not None:
            np.copyto(d.act, self._good_act)
        d.time = t
        self.q_ref = d.qpos[self._jq].copy()
        d.ctrl[self._arm_act] = self.q_ref
        d.xfrc_applied[:] = 0.0
        d.qfrc_applied[:] = 0.0
        mj.mj_forward(m, d)
        self._note_warnings()

    def state(self) -> RobotState:
        """The state after the last step (see the module docstring for every field)."""
        if self._state is not None:
            return self._state
        if not self._loaded:
            self._load()
        mj, d = self._mj, self.data
        # rows [ω, v]; positions and com are current (mj_step1)
        mj.mj_jacSite(self.model, d, *self._jac_rows, self._tcp)
        jac = self._jac_arm.copy()
        qd = self._qd_arm.copy()
        eef = self._eef_base.copy()
        eef[:3, :3] = self._tcp_rot
        eef[:3, 3] = self._tcp_pos
        # both sites sit on the gripper body with its orientation: one rotation to B turns
        # the force and torque (wrist on tool) and the accelerometer's a - g (rows of S)
        f_env, t_env = environment_wrench(self._ft_read.dot(self._ft_rot_t), self.m_grip,
                                          self._grip_com - self._ft_pos)
        objects = {}
        for name, pose, mocap in self._object_reads:
            if pose is not None:
                objects[name] = pose.copy()
            else:
                objects[name] = np.concatenate([d.mocap_pos[mocap], d.mocap_quat[mocap]])
        f1, f2 = self._finger_q.tolist()
        # positional: t_ns, q, qd, eef, eef_twist, jacobian, force, torque, gripper,
        # objects, contacts, fault (keywords cost a third more, every tick)
        self._state = RobotState(
            self.t_ns, self._q_arm.copy(), qd, eef, jac.dot(qd), jac, f_env, t_env,
            OPENING_MAX_M - f1 - f2, objects, self._contacts(), self._fault)
        self._fault = ""
        return self._state

    def _contacts(self) -> frozenset[tuple[str, str]]:
        d = self.data
        if d.ncon == 0:
            return frozenset()
        return self._classifier.classify(d.contact.geom, CONTACT_SETS_KEPT)


class KinematicBackend(_ArmBackend):
    """The same Pinocchio arm with no physics: the joints follow the IK reference exactly."""

    name = "kinematic"
    description = "UR5e-class arm kinematics only (Pinocchio; no contacts, forces or objects)"

    def scene(self) -> tuple:
        """The scene's table and the arm (task objects are not simulated here)."""
        self._load()
        if not hasattr(self, "_shapes"):
            mujoco = require("mujoco", "teleop-console[mujoco]")
            m, _ = compile_scene(mujoco, self.scene_file, frozenset())
            self._shapes = scene_shapes(mujoco, m)
        return self._shapes

    def capabilities(self) -> frozenset[str]:
        """Arm and gripper (an ideal one)."""
        return frozenset({"arm", "gripper"})

    def home(self, setup: TaskSetup) -> RobotState:
        """Go to the home posture; task objects are not simulated (none are reported)."""
        self._load()
        self.q_ref = self.q_home.copy()
        self._qd = np.zeros(len(ARM_JOINTS))
        self._grip_goal = self._grip_ref = 0.0
        self._twist, self._moving = np.zeros(6), False
        self._hold = False
        self._fault = ""
        self.t_ns = 0
        self._state = None
        return self.state()

    def step(self, dt: float) -> None:
        """Integrate the IK joint velocities over ``dt`` (s)."""
        self._load()
        if not (dt > 0 and math.isfinite(dt)):
            self._raise_fault(f"step dt must be > 0, got {dt!r}")
            return
        qd = self._ik(dt)
        if not np.all(np.isfinite(qd)):
            self._raise_fault("non-finite joint velocity (IK)")
            qd = np.zeros(len(ARM_JOINTS))
        self.q_ref = self.q_ref + qd * dt
        self._qd = qd
        g = self._grip_ref
        step = self.opts["gripper_speed"] * dt
        self._grip_ref = g + min(max(self._grip_goal - g, -step), step)
        self.t_ns += int(round(dt * 1e9))
        self._state = None

    def state(self) -> RobotState:
        """q = the reference; zero wrench; no objects or contacts."""
        if self._state is not None:
            return self._state
        self._load()
        eef, jac = self.kin.fk_jacobian(self.q_ref)
        self._state = RobotState(
            t_ns=self.t_ns, q=self.q_ref.copy(), qd=self._qd.copy(), eef=eef.copy(),
            eef_twist=jac @ self._qd, jacobian=jac.copy(), force=np.zeros(3),
            torque=np.zeros(3), gripper=OPENING_MAX_M - 2 * self._grip_ref, fault=self._fault)
        self._fault = ""
        return self._state
