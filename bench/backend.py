"""Backend benchmark (DESIGN.md §15): the MuJoCo tick split into IK, physics and task.

Runs the headless oracle pick-place trial (``profiles/demo-mujoco.toml``, seed 7) through
the real engine and times, per engine tick:
- IK: ``console.ik`` (Pinocchio FK + Jacobian at the reference, DLS step);
- physics: one 2 ms ``mj_step`` (its two halves, ``mj_step2`` then ``mj_step1``);
- state: building ``RobotState`` (kinematics, site Jacobian, wrench, contacts);
- task: ``pick-place`` update;
- the whole tick (inputs, FSM, mapper, governor, backend, task).
Both wall time and CPU time (``thread_time``) are reported: this machine is shared, so
wall figures include time spent descheduled; CPU time is what the tick costs.
Peers in the same run: ``np.linalg.pinv`` (the plain pseudo-inverse a DLS step replaces)
and the ``kinematic`` backend (no physics) on the same motion.

Beside them (``--ur``): the ``ur-rtde`` backend against ``teleop ur-sim`` (a process of its
own on 127.0.0.60): per tick, the receive (``state()`` after the wait for the controller's
next state) plus the send (``speedL``), next to the ``mujoco`` backend's send + step + state,
the ratio from the same run.

Run: ``.venv/bin/python bench/backend.py [seed] [--ur]``. Prints µs per tick and the realtime
factors (simulated seconds per wall / CPU second; target ≥ 20): the split from one
timed run, the factor itself from ``RUNS`` untimed runs of the same trial (their median),
as the timers' own cost (a few µs per tick) is no part of the tick.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RUNS = 7
"""Untimed runs of the trial per backend; the figure is their median (≈ 0.5 s each: on a
shared machine one slow stretch moves a median of three by several percent)."""


class _Timer:
    """Accumulates wall and CPU nanoseconds of one wrapped callable."""

    def __init__(self, fn):
        self.fn, self.wall, self.cpu, self.n = fn, 0, 0, 0

    def __call__(self, *args, **kwargs):
        w, c = time.perf_counter_ns(), time.thread_time_ns()
        out = self.fn(*args, **kwargs)
        self.cpu += time.thread_time_ns() - c
        self.wall += time.perf_counter_ns() - w
        self.n += 1
        return out


class _TimedMujoco:
    """The mujoco module with the two halves of ``mj_step`` timed into one ``physics``
    timer (everything else passes through)."""

    def __init__(self, mj):
        self._mj = mj
        self.physics = _Timer(None)
        for name in ("mj_step1", "mj_step2"):
            setattr(self, name, self._timed(getattr(mj, name)))

    def _timed(self, fn):
        timer = self.physics

        def call(*args):
            w, c = time.perf_counter_ns(), time.thread_time_ns()
            fn(*args)
            timer.cpu += time.thread_time_ns() - c
            timer.wall += time.perf_counter_ns() - w

        return call

    def __getattr__(self, name):
        return getattr(self._mj, name)


def _profile(task: str, backend: str):
    from console.profiles import load_profile

    profile = load_profile(str(ROOT / "profiles" / "demo-mujoco.toml")).with_task(task)
    if backend != "mujoco":
        from dataclasses import replace

        from console.profiles import PluginSpec

        profile = replace(profile, backend=PluginSpec(backend, {}))
    return profile


def plain(seed: int = 7, task: str = "pick-place", backend: str = "mujoco") -> tuple[float, float]:
    """The trial with nothing timed but the loop: realtime factors (CPU, wall)."""
    from console.engine import Session

    session = Session(_profile(task, backend), seed=seed)
    session.open()
    session.start_trial()
    limit = int(round(session.profile.engine["max_trial_s"] / session.period_s))
    w, c = time.perf_counter_ns(), time.thread_time_ns()
    while not session.task_done and session.ticks < limit:
        session.tick(session.ticks * session.period_ns)
    cpu, wall = time.thread_time_ns() - c, time.perf_counter_ns() - w
    sim_s = session.ticks * session.period_s
    session.stop_trial()
    session.close()
    return sim_s / (cpu * 1e-9), sim_s / (wall * 1e-9)


def run(seed: int = 7, task: str = "pick-place", backend: str = "mujoco") -> dict:
    """The trial with every part timed (the timers cost the tick a few µs)."""
    from console.engine import Session

    session = Session(_profile(task, backend), seed=seed, stage_timing=True)
    session.open()
    b = session.backend
    ik = _Timer(b._ik)
    b._ik = ik
    st = _Timer(type(b).state.__get__(b))
    b.state = st
    tk = _Timer(session.task.update)
    session.task.update = tk
    phys = None
    if hasattr(b, "_mj"):
        b._mj = _TimedMujoco(b._mj)
        phys = b._mj.physics
    tick = _Timer(session.tick)
    session.start_trial()
    limit = int(round(session.profile.engine["max_trial_s"] / session.period_s))
    while not session.task_done and session.ticks < limit:
        tick(session.ticks * session.period_ns)
    result = session.stop_trial()
    session.close()
    n = tick.n
    sim_s = n * session.period_s
    out = {"ticks": n, "sim_s": sim_s, "success": result.success,
           "touch": result.touch_violations, "boundary": result.boundary_violation,
           "rtf_wall": sim_s / (tick.wall * 1e-9), "rtf_cpu": sim_s / (tick.cpu * 1e-9)}
    out["stages"] = {k: v / n / 1e3 for k, v in (session.stage_ns or {}).items()}
    for name, t in (("tick", tick), ("ik", ik), ("physics", phys), ("state", st), ("task", tk)):
        if t is not None:
            out[f"{name}_wall_us"] = t.wall / n / 1e3
            out[f"{name}_cpu_us"] = t.cpu / n / 1e3
    return out


def ik_peer(n: int = 20000) -> tuple[float, float]:
    """µs per call (CPU): our DLS step vs np.linalg.pinv on the same Jacobians."""
    from teleop_mujoco.backend import ARM_JOINTS, SCENE, TCP_SITE, home_qpos

    from console.ik import ArmKinematics, IKParams, ik_step

    kin = ArmKinematics.from_mjcf(SCENE, ARM_JOINTS, TCP_SITE)
    q = home_qpos(SCENE)
    params = IKParams(kin.q_min, kin.q_max, np.full(6, np.pi), posture=q)
    _, jac = kin.fk_jacobian(q)
    tw = np.array([0.1, 0.0, 0.0, 0.05, 0.02, -0.03])
    c = time.thread_time_ns()
    for _ in range(n):
        ik_step(jac, tw, q, 0.002, params)
    ours = (time.thread_time_ns() - c) / n / 1e3
    c = time.thread_time_ns()
    for _ in range(n):
        np.linalg.pinv(jac) @ tw
    peer = (time.thread_time_ns() - c) / n / 1e3
    return ours, peer


def _per_tick(backend, ticks: int) -> dict:
    """µs per tick (wall, CPU) of send, step and state, moving slowly back and forth."""
    from console import Command, TaskSetup

    backend.home(TaskSetup())
    keys = ("send", "step", "state")
    wall, cpu = dict.fromkeys(keys, 0), dict.fromkeys(keys, 0)
    for k in range(ticks):
        v = 0.02 if (k // 250) % 2 == 0 else -0.02
        steps = (("send", backend.send, Command(np.array([0, 0, 0, 0, v, 0.0]))),
                 ("step", backend.step, 0.002), ("state", backend.state, None))
        for name, fn, arg in steps:
            w, c = time.perf_counter_ns(), time.thread_time_ns()
            fn() if arg is None else fn(arg)
            cpu[name] += time.thread_time_ns() - c
            wall[name] += time.perf_counter_ns() - w
    return {f"{n}_{kind}": d[n] / ticks / 1e3 for kind, d in (("wall", wall), ("cpu", cpu))
            for n in keys}


def round_trip(ticks: int = 2000) -> None:
    """ur-rtde (receive + send) against the simulator beside mujoco (send + step + state)."""
    import subprocess

    from console import registry

    host = "127.0.0.60"
    sim = subprocess.Popen([sys.executable, "-m", "console.cli", "ur-sim", "--host", host,
                            "--duration", "120"], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert sim.stdout is not None and sim.stdout.readline().startswith("ur-sim:")
        reg = registry()
        ur = reg.get("backend", "ur-rtde")({"host": host, "stale_s": 0.5, "watchdog_hz": 2.0})
        ur.open()
        try:
            u = _per_tick(ur, ticks)
        finally:
            ur.close()
        mj = reg.get("backend", "mujoco")({})
        mj.open()
        m = _per_tick(mj, ticks)
    finally:
        sim.terminate()
        sim.wait(timeout=20)
    for kind in ("cpu", "wall"):
        ur_rt = u[f"send_{kind}"] + u[f"state_{kind}"]
        mj_rt = m[f"send_{kind}"] + m[f"step_{kind}"] + m[f"state_{kind}"]
        print(f"  {kind:4s} µs/tick: ur-rtde receive + send {ur_rt:7.1f} (send "
              f"{u[f'send_{kind}']:.1f}, state {u[f'state_{kind}']:.1f}; waiting for the "
              f"controller's next state {u[f'step_{kind}']:.1f}); mujoco send + step + state "
              f"{mj_rt:7.1f}; ratio ur-rtde / mujoco {ur_rt / mj_rt:.2f}")


def main() -> int:
    args = [a for a in sys.argv[1:] if a != "--ur"]
    seed = int(args[0]) if args else 7
    if "--ur" in sys.argv:
        print(f"load average {open('/proc/loadavg').read().strip()} on {os.cpu_count()} "
              "cores")
        round_trip()
        return 0
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    ours, peer = ik_peer()
    print(f"IK step (DLS + limits + posture): {ours:6.1f} µs CPU; np.linalg.pinv alone "
          f"{peer:6.1f} µs (ratio {peer / ours:4.2f})")
    for backend in ("mujoco", "kinematic"):
        r = run(seed, backend=backend)
        parts = "  ".join(f"{k[:-7]} {r[k]:6.1f}" for k in r if k.endswith("_cpu_us"))
        print(f"{backend:9s} pick-place seed {seed}: {r['ticks']} ticks ({r['sim_s']:.1f} s), "
              f"success {r['success']}, touch {r['touch']}, out {r['boundary']}")
        print(f"  CPU µs/tick: {parts}")
        walls = "  ".join(f"{k[:-8]} {r[k]:6.1f}" for k in r if k.endswith("_wall_us"))
        print(f"  wall µs/tick: {walls}")
        stages = "  ".join(f"{k} {v:6.1f}" for k, v in r["stages"].items())
        print(f"  engine stages, wall µs/tick: {stages}")
        print(f"  realtime factor with the timers: {r['rtf_cpu']:.1f} (CPU), "
              f"{r['rtf_wall']:.1f} (wall)")
        runs = sorted(plain(seed, backend=backend) for _ in range(RUNS))
        cpu, wall = runs[RUNS // 2]
        print(f"  realtime factor, untimed (median of {RUNS} runs by CPU): {cpu:.1f} (CPU), "
              f"{wall:.1f} (wall; target ≥ 20); all CPU: "
              f"{', '.join(f'{x[0]:.1f}' for x in runs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
