"""CWR twist benchmark (DESIGN.md §15): IMU orientations + gyros -> rescaled twist V'.

Ours: per sample, the whole chain (quaternions -> rotations, floating-frame heading and
yaw rate, segment rates relative to FBf, singularity-free spatial twist, CWR), plus the
batched form over all samples. Peer, in the same run: ``modern_robotics.JacobianSpace``
doing only the Jacobian product ``J_s(θ) θ̇`` from the true joint state (it is handed
θ and θ̇ for free), followed by the same CWR. Both must agree to 1e-9.

Run: ``.venv/bin/python bench/cwr.py [N]``. Prints µs per sample and the ratios.

Paper reproduction (simulated operators, headless, in this file so tests can reuse it):
``bench/cwr.py tables [hand_point|spatial]`` — Tables 4–5: size and shape ratios (EEF
path vs the operator's true hand path, principal extents) for equal scales 1, 3, 5, 6, 7
and the ratios 3:5…5:3 and 4:6…6:4 (ε_l:ε_a, linear first as the paper prints them) on
the ``kinematic`` backend;
``bench/cwr.py table6 [SEEDS] [hand_point|spatial]`` — Table 6: pick-place with the
MuJoCo backend over the ratios 5:5…5:3 and 6:6…6:4, touch / boundary violations, force
stops, total time, success rate, and the clutches the operators needed;
``reach_and_hold`` — the trade-off's two halves on the ``point`` backend (the short test).
Every pair here is ``(eps_l, eps_a)``, linear first. The twist frame defaults to ``eq15``.
"""

from __future__ import annotations

import sys
import time

import modern_robotics as mr
import numpy as np
from teleop_imu import body, frames, skeleton


def make_samples(n: int, seed: int = 0):
    """Random arm states, headings, mounts -> exact IMU readings and the truth."""
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-np.pi, np.pi, (n, 5))
    theta[:, 1] = rng.uniform(-1.5, 1.5, n)
    theta_dot = rng.uniform(-3.0, 3.0, (n, 5))
    psi = rng.uniform(-np.pi, np.pi, n)
    psi_dot = rng.uniform(-1.0, 1.0, n)
    tilt = rng.uniform(-0.3, 0.3, n)
    tilt_dot = rng.uniform(-0.5, 0.5, n)
    mount = body.perturbed_mount(rng, 15.0)
    quat = np.empty((n, 3, 4))
    gyro = np.empty((n, 3, 3))
    for k in range(n):
        quat[k], gyro[k] = body.imu_readings(theta[k], theta_dot[k], psi[k], psi_dot[k], mount,
                                             tilt[k], tilt_dot[k])
    return theta, theta_dot, quat, gyro, mount


def best_of(fn, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(n: int = 5000) -> int:
    eps_l, eps_a = 5.0, 4.0
    theta, theta_dot, quat, gyro, mount = make_samples(n)
    s_list = skeleton.SCREW_AXES_UNIT

    ours = np.empty((n, 6))
    peer = np.empty((n, 6))

    def run_ours():
        for k in range(n):
            ours[k] = skeleton.cwr(frames.imu_twist(quat[k], gyro[k], mount), eps_a, eps_l)

    def run_peer():
        for k in range(n):
            peer[k] = skeleton.cwr(mr.JacobianSpace(s_list, theta[k]) @ theta_dot[k], eps_a, eps_l)

    t_ours = best_of(run_ours)
    t_peer = best_of(run_peer)
    batch = {}

    def run_batch():
        batch["v"] = skeleton.cwr(frames.imu_twist_batch(quat, gyro, mount), eps_a, eps_l)

    t_batch = best_of(run_batch)
    err = max(np.abs(ours - peer).max(), np.abs(batch["v"] - peer).max())
    us = lambda t: 1e6 * t / n  # noqa: E731
    print(f"CWR twist, {n} samples (ε_l:ε_a = {eps_l:g}:{eps_a:g})")
    print(f"  modern_robotics.JacobianSpace @ θ̇ : {us(t_peer):8.2f} µs/sample")
    print(f"  ours, per sample (IMU -> V')      : {us(t_ours):8.2f} µs/sample"
          f"   ratio {t_peer / t_ours:6.1f}x")
    print(f"  ours, batched                      : {us(t_batch):8.3f} µs/sample"
          f"   ratio {t_peer / t_batch:6.0f}x")
    print(f"  max |ours - peer| = {err:.2e}  (required <= 1e-9)")
    ok = err <= 1e-9 and t_peer / t_ours >= 20.0
    print("  PASS" if ok else "  FAIL (need >= 20x per sample and 1e-9)")
    return 0 if ok else 1


EQUAL_SCALES = [(1, 1), (3, 3), (5, 5), (6, 6), (7, 7)]
"""(eps_l, eps_a) pairs, linear first as the paper's Tables 4–6 print them."""
RATIOS_5 = [(3, 5), (4, 5), (5, 5), (5, 4), (5, 3)]
RATIOS_6 = [(4, 6), (5, 6), (6, 6), (6, 5), (6, 4)]
TABLE6 = [(5, 5), (5, 4), (5, 3), (6, 6), (6, 5), (6, 4)]
ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent


def circle_ratios(eps_l: float, eps_a: float, seed: int = 0, laps: int = 2,
                  backend: str = "kinematic", period_s: float = 0.002,
                  twist_frame: str = "eq15", prelude_s: float = 4.0) -> dict:
    """One simulated circle drawing: EEF vs true-hand size and shape ratios."""
    from teleop_mujoco.tasks import size_shape

    from console.engine import Session
    from console.profiles import load_profile

    prof = load_profile(str(ROOT / "profiles" / "demo-imu.toml"), overrides=[
        f"mapper.eps_a={eps_a}", f"mapper.eps_l={eps_l}", f"backend.plugin=\"{backend}\"",
        "task.plugin=\"circle\"", "input.arm.behaviour=\"circle\"",
        f"input.arm.circle_laps={laps}", f"engine.period_s={period_s}",
        f"mapper.twist_frame=\"{twist_frame}\"", f"input.arm.prelude_s={prelude_s}"])
    session = Session(prof, seed=seed)
    session.open()
    session.start_trial()
    src = next(iter(session.sources.values()))
    eef, hand = [], []
    limit = int(60.0 / session.period_s)
    try:
        for k in range(limit):
            session.tick(k * session.period_ns)
            op, circle = src.op, src.op.behaviour  # the operator and its circle planner
            drawing = op.stage == "task" and circle.p0 is not None and \
                circle.script_t <= src.opts["circle_period_s"] * laps
            if drawing and k % max(1, int(round(0.01 / session.period_s))) == 0:
                eef.append(session.state.position.copy())
                hand.append(np.asarray(src.last_sample.values["truth"]).copy())
            if op.stage == "task" and circle.script_t > src.opts["circle_period_s"] * laps + 0.5:
                break
    finally:
        session.close()
    e_size, e_shape = size_shape(np.array(eef))
    h_size, h_shape = size_shape(np.array(hand))
    return {"eps_l": eps_l, "eps_a": eps_a, "size_ratio": e_size / h_size,
            "shape_ratio": e_shape / h_shape, "eef_size_m": e_size, "hand_size_m": h_size,
            "samples": len(eef)}


def tables(seed: int = 0, **kw) -> list[dict]:
    """Tables 4–5 (simulated): print and return the rows."""
    rows = []
    for title, grid in (("Table 4: equal scales", EQUAL_SCALES),
                        ("Table 5a: ratios at eps 5", RATIOS_5),
                        ("Table 5b: ratios at eps 6", RATIOS_6)):
        print(f"{title}  (ε_l:ε_a; size ratio = EEF/hand, shape ratio = EEF/hand)")
        for el, ea in grid:
            r = circle_ratios(el, ea, seed, **kw)
            rows.append(r)
            print(f"  {el}:{ea}   size {r['size_ratio']:6.3f}   shape {r['shape_ratio']:6.3f}"
                  f"   (EEF {r['eef_size_m'] * 1000:6.1f} mm, hand {r['hand_size_m'] * 1000:5.1f}"
                  " mm)")
    print("  paper values: not available in this environment (the article's tables could "
          "not be retrieved); compare trends only.")
    return rows


def _run_counting_clutches(prof, seed: int, duration_s: float | None = None, each=None):
    """Run one headless trial; return (session report, clutches entered).

    ``each(session)`` runs after every tick (sampling for the caller)."""
    from console import Mode
    from console.engine import Session

    session = Session(prof, seed=seed)
    clutches, was = 0, False
    limit_s = duration_s if duration_s is not None else prof.engine["max_trial_s"]
    try:
        session.open()
        session.start_trial()
        limit = int(round(limit_s / session.period_s))
        while not session.task_done and session.ticks < limit:
            session.tick(session.ticks * session.period_ns)
            now = session.fsm.mode is Mode.CLUTCH
            clutches += int(now and not was)
            was = now
            if each is not None:
                each(session)
        session.stop_trial()
    finally:
        session.close()
    return session.report(0.0), clutches


def _pick_place(args: tuple) -> dict:
    el, ea, seed, frame = args
    from console.profiles import load_profile

    prof = load_profile(str(ROOT / "profiles" / "demo-imu.toml"),
                        overrides=[f"mapper.eps_a={ea}", f"mapper.eps_l={el}",
                                   f"mapper.twist_frame=\"{frame}\""])
    r, clutches = _run_counting_clutches(prof, seed)
    return {"eps_l": el, "eps_a": ea, "seed": seed, "success": bool(r["success"]),
            "touch": int(r["touch_violations"]), "out": bool(r["boundary_violation"]),
            "time_s": r["total_time_s"], "force_stops": int(r["force_stops"]),
            "max_force_n": float(r["max_force_n"]), "clutches": clutches,
            "latched": r["latched"]}


def reach_and_hold(eps_l: float, eps_a: float, seed: int = 0, frame: str = "eq15",
                   target=(0.4, -0.3, 0.3), hold_s: float = 6.0) -> dict:
    """Table 6's trade-off in its two halves, through the real chain (``imu-sim`` -> ``cwr``
    -> governor -> ``point`` backend, 10 ms period).

    The operator brings the TCP from home (0.4, 0, 0.3) to ``target`` (B, m; 0.3 m away, a
    carry's length) and holds it there. Returns ``time_s`` from engaging to the first
    arrival within 10 mm, the ``clutches`` needed, and ``scatter_m``, the RMS distance of
    the TCP from its mean over the ``hold_s`` after the first 2 s at the target: the
    operator's own hand noise as the scheme scales it.
    """
    from console import Mode
    from console.profiles import load_profile

    prof = load_profile(str(ROOT / "profiles" / "demo-imu.toml"), overrides=[
        f"mapper.eps_a={eps_a}", f"mapper.eps_l={eps_l}", f"mapper.twist_frame=\"{frame}\"",
        'backend.plugin="point"', 'task.plugin="reach"', "engine.period_s=0.01",
        "input.arm.prelude_s=2.0", f"task.target={list(target)}", "task.jitter=0.0",
        "task.hold_s=60.0"])
    goal = np.asarray(target, dtype=float)
    seen = {"engaged": None, "arrived": None, "held": []}

    def each(session) -> None:
        t = session.ticks * session.period_s
        if seen["engaged"] is None and session.fsm.mode is Mode.COARSE:
            seen["engaged"] = t
        if seen["arrived"] is None and np.linalg.norm(session.state.position - goal) < 0.01:
            seen["arrived"] = t
        if seen["arrived"] is not None and t > seen["arrived"] + 2.0:
            seen["held"].append(session.state.position.copy())
            if t > seen["arrived"] + 2.0 + hold_s:
                session.task_done = True

    r, clutches = _run_counting_clutches(prof, seed, duration_s=40.0, each=each)
    held = np.array(seen["held"]).reshape(-1, 3)
    scatter = float(np.sqrt(((held - held.mean(axis=0)) ** 2).sum(axis=1).mean())) \
        if len(held) else float("nan")
    arrived = seen["arrived"]
    return {"eps_l": eps_l, "eps_a": eps_a, "seed": seed, "clutches": clutches,
            "time_s": None if arrived is None else arrived - seen["engaged"],
            "scatter_m": scatter, "latched": r["latched"]}


def table6(seeds: int = 20, workers: int = 2, ratios=TABLE6, frame: str = "eq15"
           ) -> list[dict]:
    """Table 6 (simulated): pick-place over ratios x seeds; prints the paper's layout."""
    import multiprocessing as mp

    jobs = [(el, ea, s, frame) for el, ea in ratios for s in range(seeds)]
    rows = []
    with mp.get_context("spawn").Pool(workers) as pool:
        for r in pool.imap_unordered(_pick_place, jobs):
            rows.append(r)
            print(f"    {r['eps_l']:g}:{r['eps_a']:g} seed {r['seed']:2d}  success "
                  f"{r['success']!s:5}  touch {r['touch']}  out {r['out']!s:5}  time "
                  f"{r['time_s']}  F_max {r['max_force_n']:.0f} N  stops {r['force_stops']}"
                  f"  clutches {r['clutches']}  {r['latched'] or ''}", flush=True)
    print(f"Table 6 (simulated operators, {seeds} seeds each; ε_l:ε_a; twist_frame "
          f"{frame})")
    print("  ratio   success  touch/trial  out/trial  time_s (mean of successes)  "
          "F_max mean  stops/trial  clutches/trial")
    summary = []
    for el, ea in ratios:
        mine = [r for r in rows if (r["eps_l"], r["eps_a"]) == (el, ea)]
        ok = [r for r in mine if r["success"]]
        t = float(np.mean([r["time_s"] for r in ok])) if ok else float("nan")
        row = {"ratio": f"{el}:{ea}", "success": len(ok) / len(mine),
               "force_stops": float(np.mean([r["force_stops"] for r in mine])),
               "max_force_n": float(np.mean([r["max_force_n"] for r in mine])),
               "touch": float(np.mean([r["touch"] for r in mine])),
               "clutches": float(np.mean([r["clutches"] for r in mine])),
               "out": float(np.mean([r["out"] for r in mine])), "time_s": t}
        summary.append(row)
    best = min(summary, key=lambda r: (r["touch"] + r["out"], r["time_s"]))
    for row in summary:
        mark = "*" if row is best else " "
        print(f"  {row['ratio']:5s}{mark}  {row['success']:6.0%}   {row['touch']:8.2f}"
              f"   {row['out']:8.2f}   {row['time_s']:8.1f}   {row['max_force_n']:17.0f}"
              f"   {row['force_stops']:8.2f}   {row['clutches']:10.2f}")
    return summary


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "tables":   # `tables [hand_point|spatial]`
        tables(twist_frame=sys.argv[2] if len(sys.argv) > 2 else "eq15")
        sys.exit(0)
    if len(sys.argv) > 1 and sys.argv[1] == "table6":   # `table6 SEEDS [hand_point|spatial]`
        table6(int(sys.argv[2]) if len(sys.argv) > 2 else 20,
               frame=sys.argv[3] if len(sys.argv) > 3 else "eq15")
        sys.exit(0)
    if len(sys.argv) > 1 and sys.argv[1] == "success":   # e.g. `success 5 4 20` (ε_l ε_a)
        el, ea, n = float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
        rows = table6(n, ratios=[(el, ea)])
        sys.exit(0 if rows[0]["success"] >= 0.9 else 1)
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 5000))
