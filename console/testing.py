"""Pytest plugin: contract suites every plugin class gets for free (DESIGN.md §16).

Installed through the ``pytest11`` entry point. A test that takes one of the fixtures
``input_plugin``, ``mapper_plugin``, ``backend_plugin``, ``task_plugin`` or
``feedback_plugin`` is parametrised over every registered class of that kind; call the
matching ``check_*`` function on it::

    def test_my_sources(input_plugin):
        check_input_source(input_plugin)

Fixture ``teleop_user_dir`` points ``TELEOP_USER_DIR`` at a temporary folder.

A plugin author's CI checks only their own plugins with ``pytest --teleop-plugins
NAME,...`` (plugin names or entry-point names, e.g. their package's) or by marking a test
``@pytest.mark.teleop_plugins("NAME", ...)``; ``--teleop-plugins-dir DIR`` adds one-off
plugin files as ``teleop --plugins-dir`` does. The mapper suite then feeds samples of the
selected sources only, so no other installed device is opened.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest

from console.interfaces import (
    FeedbackSink,
    InputSource,
    Mapper,
    Plugin,
    PluginContext,
    RobotBackend,
    Task,
)
from console.plausibility import SampleBounds, check_sample
from console.profiles import check_value
from console.types import (
    Command,
    Feedback,
    Limits,
    Mode,
    RobotState,
    SafetyStatus,
    Sample,
    SourceHealth,
    TaskSetup,
    TaskStatus,
    TaskView,
    TrialResult,
)

FIXTURE_KINDS = {"input_plugin": "input", "mapper_plugin": "mapper",
                 "backend_plugin": "backend", "task_plugin": "task",
                 "feedback_plugin": "feedback"}
NON_BLOCKING_S = 0.02
"""A ``read`` / ``map`` / ``feed`` call must return within this (s)."""


_options: dict[str, Any] = {"plugins": None, "plugins_dir": None}
"""The session's ``--teleop-plugins`` selection (a set, or None for all) and
``--teleop-plugins-dir``."""


def pytest_addoption(parser: pytest.Parser) -> None:
    """``--teleop-plugins NAME,...`` and ``--teleop-plugins-dir DIR``."""
    group = parser.getgroup("teleop", "teleop-console plugin contracts")
    group.addoption("--teleop-plugins", metavar="NAME,...", default=None,
                    help="run the *_plugin contract fixtures over these plugins only "
                         "(plugin names or entry-point names)")
    group.addoption("--teleop-plugins-dir", metavar="DIR", default=None,
                    help="also load one-off plugin .py files from DIR")


def pytest_configure(config: pytest.Config) -> None:
    """Register the marker; remember the selection."""
    config.addinivalue_line("markers", "teleop_plugins(*names): run this test's *_plugin "
                            "fixtures over these plugins only (names or entry-point names)")
    raw = config.getoption("teleop_plugins", None)
    _options["plugins"] = None if raw is None else {n.strip() for n in raw.split(",")
                                                    if n.strip()}
    _options["plugins_dir"] = config.getoption("teleop_plugins_dir", None)


def selected(kind: str, only: set[str] | None = None) -> list[type[Plugin]]:
    """The registered classes of ``kind`` the session (and ``only``) selects, by name."""
    from console.plugins import registry

    reg = registry(_options["plugins_dir"])
    out = []
    for name in reg.names(kind):
        info = reg.plugins[kind][name]
        for wanted in (_options["plugins"], only):
            if wanted is not None and not {info.name, info.package} & wanted:
                break
        else:
            out.append(info.cls)
    return out


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """Parametrise the ``*_plugin`` fixtures over the registry (or the selection)."""
    marker = metafunc.definition.get_closest_marker("teleop_plugins")
    only = set(marker.args) if marker is not None else None
    for fixture, kind in FIXTURE_KINDS.items():
        if fixture in metafunc.fixturenames:
            classes = selected(kind, only)
            metafunc.parametrize(fixture, classes, ids=[c.name for c in classes])


@pytest.fixture
def teleop_user_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A temporary operator directory (``TELEOP_USER_DIR``)."""
    monkeypatch.setenv("TELEOP_USER_DIR", str(tmp_path / "user"))
    yield tmp_path / "user"


def context(role: str = "contract", seed: int = 1) -> PluginContext:
    """A context like the engine's, with a temporary-free user dir from the environment."""
    from console.profiles import user_dir

    return PluginContext(role=role, seed=seed, period_s=0.002, user_dir=user_dir())


def check_declarations(cls: type[Plugin]) -> None:
    """Name, one-line description, options with valid, in-bounds defaults; ``validate`` of
    the defaults is a list of one-line strings."""
    assert cls.name and cls.name == cls.name.strip(), cls
    assert cls.description and "\n" not in cls.description, cls
    seen = set()
    for opt in cls.options:
        assert opt.name not in seen, f"{cls.name}: option {opt.name} declared twice"
        seen.add(opt.name)
        assert opt.doc, f"{cls.name}.{opt.name} has no doc"
        assert check_value(opt, opt.default) == "", (cls.name, opt.name, opt.default)
    problems = cls.validate({o.name: o.default for o in cls.options})
    assert isinstance(problems, list), f"{cls.name}.validate must return a list of str"
    for p in problems:
        assert isinstance(p, str) and p and "\n" not in p, (cls.name, p)


def check_attachments(plugin: Plugin) -> None:
    """``attachments()``: name -> (media type, bytes)."""
    from console.recording import attachments_problem

    problem = attachments_problem(plugin.attachments())
    assert not problem, f"{plugin.name}.attachments(): {problem}"


def dummy_state(n: int = 6) -> RobotState:
    """A plausible arm state in B: TCP at (0.4, 0, 0.3), identity-like Jacobian."""
    eef = np.eye(4)
    eef[:3, 3] = [0.4, 0.0, 0.3]
    jac = np.zeros((6, n))
    jac[:min(6, n), :min(6, n)] = np.eye(min(6, n))
    return RobotState(t_ns=0, q=np.zeros(n), qd=np.zeros(n), eef=eef, eef_twist=np.zeros(6),
                      jacobian=jac, force=np.zeros(3), torque=np.zeros(3), gripper=0.085)


def _finite_sample(s: Sample) -> bool:
    return all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in s.values.values())


def _timed(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    elapsed = time.perf_counter() - t0
    return out, elapsed


@functools.cache
def samples_from_sources(n_reads: int = 200) -> tuple[Sample, ...]:
    """One valid sample from every selected source that produces one without hardware."""
    out = []
    for cls in selected("input"):
        src = cast(InputSource, cls(None, context(cls.name)))
        try:
            src.open()
            state = dummy_state()
            view = TaskView(0, state.position, state.gripper)
            for k in range(n_reads):
                src.observe(state, view)
                s = src.read(k * 2_000_000)
                if s is not None and s.valid and s.values:
                    out.append(s)
                    break
        finally:
            src.close()
    return tuple(out)


def poisoned(sample: Sample) -> Sample:
    """The same sample with every value replaced by NaN (and still marked valid)."""
    values = {k: np.full(np.shape(v), np.nan) for k, v in sample.values.items()}
    return Sample(sample.t_ns, sample.source, sample.kind, values, sample.events)


def check_input_source(cls: type[InputSource], *, timing: bool = True) -> None:
    """Defaults construct; open/close twice; wants_view is a bool; read never blocks
    (each call under ``NON_BLOCKING_S`` of wall time, checked when ``timing``: a loaded CI
    may pass False in a test it runs always and keep a ``timing``-marked one with True);
    samples finite or invalid; valid samples within the class's declared ``bounds``."""
    check_declarations(cls)
    assert cls.bounds is None or isinstance(cls.bounds, SampleBounds), \
        f"{cls.name}.bounds must be a SampleBounds or None"
    src = cls(None, context())
    src.open()
    src.open()
    state = dummy_state()
    view = TaskView(0, state.position, state.gripper)
    worst = 0.0
    previous: Sample | None = None
    for k in range(100):
        assert isinstance(src.wants_view(k * 2_000_000), bool), "wants_view must be a bool"
        src.observe(state, view)
        sample, elapsed = _timed(src.read, k * 2_000_000)
        worst = max(worst, elapsed)
        if sample is not None:
            assert isinstance(sample, Sample)
            assert sample.valid is False or _finite_sample(sample), sample
            if sample.valid:
                problem = check_sample(sample, cls.bounds, previous)
                assert not problem, f"{cls.name} sample outside its bounds: {problem}"
                previous = sample
    health = src.health(200 * 2_000_000)
    assert isinstance(health, SourceHealth)
    check_attachments(src)
    src.close()
    src.close()
    if timing:
        assert worst < NON_BLOCKING_S, f"{cls.name}.read took {worst * 1e3:.1f} ms"


def check_mapper(cls: type[Mapper], samples: tuple[Sample, ...] | None = None, *,
                 timing: bool = True) -> None:
    """Finite commands in every mode, also from empty and NaN-poisoned samples; each call
    under ``NON_BLOCKING_S`` of wall time when ``timing`` (as in ``check_input_source``)."""
    check_declarations(cls)
    samples = samples_from_sources() if samples is None else samples
    mapper = cls(None, context())
    state = dummy_state()
    mapper.reset(state)
    check_attachments(mapper)
    for v in mapper.scales().values():
        assert math.isfinite(v)
    batches: list[dict[str, Sample]] = [{}] + [{"a": s} for s in samples] + [
        {"a": poisoned(s)} for s in samples]
    for batch in batches:
        for mode in Mode:
            cmd, elapsed = _timed(mapper.map, batch, mode, state, 0.002)
            assert isinstance(cmd, Command), cmd
            assert np.shape(cmd.twist) == (6,) and np.all(np.isfinite(cmd.twist)), (mode, cmd)
            assert cmd.gripper is None or math.isfinite(cmd.gripper)
            assert elapsed < NON_BLOCKING_S or not timing, f"{cls.name}.map took {elapsed} s"
    for mode in (Mode.STANDBY, Mode.CLUTCH):
        cmd = mapper.map(batches[-1] if samples else {}, mode, state, 0.002)
        assert np.allclose(cmd.twist, 0.0), f"{cls.name} moves in {mode.name}"
    frames = mapper.frames()
    assert isinstance(frames, Mapping), f"{cls.name}.frames() must return a mapping"
    for child, item in frames.items():
        assert isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str), \
            f"{cls.name}.frames()[{child!r}] must be (parent, (4, 4) pose)"
        _check_pose(f"{cls.name}.frames()[{child!r}]", item[1])


def _finite_state(s: RobotState) -> bool:
    return all(np.all(np.isfinite(np.asarray(getattr(s, f.name), dtype=float)))
               for f in fields(s) if f.name in ("q", "qd", "eef", "eef_twist", "force", "torque",
                                                "gripper"))


def check_backend(cls: type[RobotBackend], options: dict[str, Any] | None = None) -> None:
    """open/close twice; home, hold, steps stay finite; a NaN command moves nothing.
    ``options``: the backend's options (a device backend's address, e.g. its simulator's)."""
    check_declarations(cls)
    backend = cls(options, context())
    backend.open()
    backend.open()
    state = backend.home(TaskSetup())
    assert isinstance(state, RobotState) and _finite_state(state)
    lim = backend.limits()
    assert isinstance(lim, Limits) and lim.q_min.shape == lim.q_max.shape == lim.qd_max.shape
    assert lim.q_min.size in (0, state.q.size)
    for _ in range(20):
        backend.send(Command.hold())
        backend.step(0.002)
    held = backend.state()
    assert _finite_state(held) and not held.fault, held.fault
    backend.send(Command(np.full(6, np.nan), float("nan")))
    for _ in range(20):
        backend.step(0.002)
    after = backend.state()
    assert _finite_state(after)
    assert np.linalg.norm(after.position - held.position) < 1e-3, "a NaN command moved the robot"
    check_frames_and_scene(backend, held)
    check_hold(backend)
    check_attachments(backend)
    backend.close()
    backend.close()


def _check_pose(what: str, pose: Any) -> None:
    t = np.asarray(pose, dtype=float)
    assert t.shape == (4, 4) and np.all(np.isfinite(t)), f"{what}: not a finite (4, 4) pose"
    assert np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-6) and np.allclose(
        t[3], [0, 0, 0, 1]), f"{what}: not a rigid transform"


def check_frames_and_scene(backend: RobotBackend, state: RobotState) -> None:
    """``frames(state)``: links with rigid poses whose parents come first (or are
    ``base``); ``scene()``: valid ``Shape`` values, each in a frame ``/tf`` will hold."""
    from console.recording.scene import shape_problem

    name = type(backend).name
    frames = backend.frames(state)
    assert isinstance(frames, Mapping), f"{name}.frames() must return a mapping"
    known = {"base"}
    for link, item in frames.items():
        assert isinstance(link, str) and isinstance(item, tuple) and len(item) == 2, \
            f"{name}.frames()[{link!r}] must be (parent, (4, 4) pose in B)"
        parent, pose = item
        assert parent in known, (f"{name}.frames(): {link!r} hangs from {parent!r}, not base "
                                 f"nor a frame listed before it")
        _check_pose(f"{name}.frames()[{link!r}]", pose)
        known.add(link)
    shapes = backend.scene()
    assert isinstance(shapes, tuple), f"{name}.scene() must return a tuple of Shapes"
    where = known | set(state.objects) | {"tool"}
    for shape in shapes:
        problem = shape_problem(shape)
        assert not problem, f"{name}: {problem}"
        assert shape.frame in where, (f"{name}: scene shape {shape.name!r} is in frame "
                                      f"{shape.frame!r}, which /tf does not hold")


HOLD_SPEED = 0.05
"""The TCP speed ``check_hold`` holds from (m/s)."""


def check_hold(backend: RobotBackend, dt: float = 0.002) -> None:
    """``hold()`` from another thread while a loop steps at ``HOLD_SPEED``: beyond the
    step under way (and one more, for a physics backend's servo) the TCP moves, over 20
    steps, no more than one step's travel at that speed; twice is harmless; the hold
    lasts through non-zero sends until a zero twist, and then motion resumes."""
    backend.home(TaskSetup())
    moving = Command(np.array([0.0, 0.0, 0.0, HOLD_SPEED, 0.0, 0.0]))
    backend.send(moving)
    path: list[np.ndarray] = []
    at: list[int] = []
    after_hold = 20

    def loop() -> None:  # steps on until 20 steps after hold() (at most 5000 in all)
        while len(path) < 5000 and not (at and len(path) >= at[0] + 2 + after_hold):
            backend.step(dt)
            path.append(backend.state().position.copy())
            if at:
                backend.send(moving)  # a late tick's stale command: the hold keeps
            time.sleep(0)

    thread = threading.Thread(target=loop)
    thread.start()
    while len(path) < 30 and thread.is_alive():
        time.sleep(1e-4)
    backend.hold()
    at.append(len(path))  # (the loop may have stepped since: held steps, not counted)
    backend.hold()
    thread.join()
    k = at[0] + 2  # the step under way when hold() came, and one after it
    run = len(path)
    assert run == k + after_hold, (run, k)
    after = float(np.linalg.norm(path[-1] - path[k]))
    before = float(np.linalg.norm(path[k - 2] - path[max(k - 2 - (run - k), 0)]))
    assert before > 0.5 * HOLD_SPEED * dt * min(run - k, k - 2), (before, "did not move")
    assert after <= HOLD_SPEED * dt, f"{type(backend).name}: moved {after:.2e} m after hold()"
    backend.send(Command.hold())
    backend.send(moving)
    start = backend.state().position.copy()
    for _ in range(20):
        backend.step(dt)
    assert np.linalg.norm(backend.state().position - start) > 0.5 * HOLD_SPEED * dt * 20 * 0.5, \
        "no motion after the hold was released by a zero twist"


def check_task(cls: type[Task]) -> None:
    """reset/update/result/view work, also on a state without the task's objects."""
    check_declarations(cls)
    task = cls(None, context())
    setup = task.reset(np.random.default_rng(0))
    assert isinstance(setup, TaskSetup)
    state = dummy_state()
    for _ in range(10):
        status = task.update(state, SafetyStatus(), [])
        assert isinstance(status, TaskStatus)
    assert isinstance(task.result(), TrialResult)
    assert isinstance(task.view(state), TaskView)
    check_attachments(task)


def check_feedback(cls: type[FeedbackSink]) -> None:
    """Finite feedback from zero, large and NaN wrenches."""
    check_declarations(cls)
    sink = cls(None, context())
    sink.open()
    for f in (np.zeros(3), np.array([100.0, -80.0, 5.0]), np.full(3, np.nan)):
        fb = sink.feed(f, np.zeros(3), SafetyStatus())
        assert isinstance(fb, Feedback) and all(math.isfinite(x) for x in fb.vibration_hz)
    check_attachments(sink)
    sink.close()
    sink.close()
