"""Per-user TOML profiles: lookup, validation against what plugins declare, defaults.

Sections (DESIGN.md §14): ``[operator]``, ``[engine]``, ``[input.<role>]`` (one or more
sources), ``[mapper]``, ``[backend]``, ``[task]``, ``[safety]``, ``[feedback.<role>]``,
``[ui]`` / ``[ui.keys]``. Plugin sections hold ``plugin = "name"`` plus that plugin's
options. Every problem in a file is collected as ``FILE:LINE: message`` and raised
together in one ``ProfileError``; nothing starts on an invalid profile.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import math
import os
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from console.errors import PluginError, ProfileError
from console.files import file_kind, open_regular
from console.interfaces import Option
from console.safety import SAFETY_OPTIONS, SafetyConfig, contradictions

ENGINE_OPTIONS = (
    Option("period_s", "float", 0.002, "control period (s); 0.002 = 500 Hz", min=0.0005, max=0.1),
    Option("max_trial_s", "float", 180.0, "a trial ends unfinished after this (s)",
           min=0.1, max=86400.0),
    Option("snapshot_hz", "float", 30.0, "UI snapshot rate (Hz)", min=1.0, max=120.0),
    Option("seed", "int", 0, "default session seed", min=0, max=2**32 - 1),
    Option("rt_priority", "int", 50, "SCHED_FIFO priority of a real-time loop where the OS "
           "permits (1-99, as ros2_control's thread_priority); 0 = normal scheduling",
           min=0, max=99),
    Option("rt_idle_latency_us", "int", 0, "a real-time loop's core may take this long to leave "
           "an idle state while the loop runs (µs, Linux PM QoS, as cyclictest's --latency): "
           "0 = the idle core polls instead of halting; -1 = no request", min=-1, max=10_000_000),
)
OPERATOR_OPTIONS = (
    Option("name", "str", "", "the operator's name"),
    Option("description", "str", "", "a note on this profile"),
)
UI_OPTIONS = (
    Option("refresh_hz", "float", 30.0, "dashboard refresh rate (Hz)", min=1.0, max=60.0),
)
DEFAULT_KEYS = {
    "estop": "space", "recover": "r", "trial": "t", "switch_profile": "p",
    "clutch": "c", "keyboard": "k", "help": "question_mark", "log": "l", "view": "w",
    "quit": "q",
}
"""The dashboard's own binding id -> default key (Textual key names). The mapper's scale
keys (``<scale>_down`` / ``<scale>_up``) come from its ``scale_specs``; ``[ui.keys]``
remaps both."""

PLUGIN_SECTIONS = {"mapper": "mapper", "backend": "backend", "task": "task"}
FIXED_SECTIONS = {"operator": OPERATOR_OPTIONS, "engine": ENGINE_OPTIONS,
                  "safety": SAFETY_OPTIONS}
ALL_SECTIONS = [*FIXED_SECTIONS, "input", "mapper", "backend", "task", "feedback", "ui"]
DEFAULT_PROFILES = ("demo-leap", "demo-imu", "demo-mujoco", "demo-point")
"""The embedded default profile: the first of these that exists."""


@dataclass(frozen=True)
class PluginSpec:
    """A plugin chosen in a profile: its name and validated options (defaults filled)."""

    plugin: str
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Profile:
    """A validated profile.

    Attributes:
        name: profile name (file stem). path: where it came from (None if built in code).
        text: the TOML text as read (recorded verbatim). inputs / feedback: role -> spec.
        mapper, backend, task: the chosen plugins. safety: governor settings.
        engine, operator, ui: plain option dicts. ui_keys: binding id -> key.
    """

    name: str
    path: Path | None
    text: str
    inputs: dict[str, PluginSpec]
    mapper: PluginSpec
    backend: PluginSpec
    task: PluginSpec
    feedback: dict[str, PluginSpec]
    safety: SafetyConfig
    engine: dict[str, Any]
    operator: dict[str, Any]
    ui: dict[str, Any]
    ui_keys: dict[str, str]
    plugins_dir: str | None = None
    """The one-off plugin folder of the registry that validated it: the engine process
    loads the same plugins (None: entry points only)."""

    @property
    def sha256(self) -> str:
        """sha256 of the profile text."""
        return hashlib.sha256(self.text.encode()).hexdigest()

    def effective(self) -> dict[str, Any]:
        """The profile as a plain dict with every default filled in."""
        spec = lambda s: {"plugin": s.plugin, **s.options}  # noqa: E731
        return {
            "operator": dict(self.operator),
            "engine": dict(self.engine),
            "input": {r: spec(s) for r, s in self.inputs.items()},
            "mapper": spec(self.mapper),
            "backend": spec(self.backend),
            "task": spec(self.task),
            "safety": {o.name: getattr(self.safety, o.name) for o in SAFETY_OPTIONS},
            "feedback": {r: spec(s) for r, s in self.feedback.items()},
            "ui": {**self.ui, "keys": dict(self.ui_keys)},
        }

    def with_task(self, task: str, registry: Any = None) -> Profile:
        """The same profile with another task (its default options), found in ``registry``
        (default: the one for ``plugins_dir``)."""
        return replace(self, task=self._spec_defaults("task", task, registry))

    def with_operator(self, source: str, registry: Any = None) -> Profile:
        """The same profile with every input source replaced by ``source`` (defaults)."""
        return replace(self, inputs={"operator": self._spec_defaults("input", source,
                                                                     registry)})

    def _spec_defaults(self, kind: str, name: str, registry: Any) -> PluginSpec:
        if registry is None:
            from console.plugins import registry as load

            registry = load(self.plugins_dir)
        cls = registry.get(kind, name)
        options = {o.name: o.default for o in cls.options}
        problems = cls.validate(dict(options))
        if problems:  # e.g. ``--operator replay``: no file to replay
            raise ProfileError([f"{kind} {name!r} with its default options: {p}"
                                for p in problems])
        return PluginSpec(name, options)


# ---------------------------------------------------------------------------- lookup


def user_dir() -> Path:
    """The operator's directory: ``TELEOP_USER_DIR`` or the platform's user config dir."""
    env = os.environ.get("TELEOP_USER_DIR")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_config_dir("teleop-console"))


def recordings_dir() -> Path:
    """Where the console records: ``TELEOP_USER_DIR/recordings`` or the platform's user
    data dir (``~/.local/share/teleop-console/recordings`` on Linux)."""
    env = os.environ.get("TELEOP_USER_DIR")
    if env:
        return Path(env) / "recordings"
    import platformdirs

    return Path(platformdirs.user_data_dir("teleop-console")) / "recordings"


def shipped_profiles_dir() -> Path:
    """The ``profiles/`` folder shipped beside the package (the examples)."""
    return Path(__file__).resolve().parent.parent / "profiles"


def list_profiles() -> list[tuple[str, Path]]:
    """(name, path) of every profile: the user's first, then the shipped examples."""
    seen: dict[str, Path] = {}
    for folder in (user_dir() / "profiles", shipped_profiles_dir()):
        for path in sorted(folder.glob("*.toml")) if folder.is_dir() else ():
            seen.setdefault(path.stem, path)
    return list(seen.items())


def resolve(name_or_path: str | Path) -> Path:
    """A profile path from a name (user dir, then shipped examples) or a path."""
    text = str(name_or_path)
    path = Path(text).expanduser()
    if path.suffix == ".toml" or os.sep in text or path.exists():
        problem = _not_a_file(path)
        if problem:
            raise ProfileError([f"{path}: {problem}"])
        return path
    for name, p in list_profiles():
        if name == text:
            return p
    names = [n for n, _ in list_profiles()]
    hint = difflib.get_close_matches(text, names, n=1)
    raise ProfileError([f"no profile named {text!r}" + (f"; did you mean {hint[0]!r}?" if hint
                        else "") + f" (profiles: {', '.join(names) or 'none'})"])


def _not_a_file(path: Path) -> str:
    """Why ``path`` cannot be read as a profile ("" when it is a regular file)."""
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return "no such profile file"
    except OSError as exc:
        return f"cannot read: {exc.strerror or exc}"
    what = file_kind(mode)
    if what == "a directory":
        return "is a directory, not a profile file"
    return f"is {what}, not a regular file: a profile must be a .toml file" if what else ""


def read_profile_text(path: Path) -> str:
    """The text of a profile file; a FIFO, a device or a directory is refused without
    blocking on it (``console.files.open_regular``). A UTF-8 byte-order mark is kept
    (``parse_profile`` drops it)."""
    try:
        fd, what = open_regular(path)
    except OSError as exc:
        problem = _not_a_file(path) or f"cannot read: {exc.strerror or exc}"
        raise ProfileError([f"{path}: {problem}"]) from None
    if what:
        raise ProfileError([f"{path}: {_not_a_file(path) or 'not a regular file'}"])
    with os.fdopen(fd, "rb") as f:
        try:
            data = f.read()
        except OSError as exc:
            raise ProfileError([f"{path}: cannot read: {exc.strerror or exc}"]) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ProfileError([f"{path}:{line}: not UTF-8 text ({exc.reason} at byte "
                            f"{exc.start})"]) from None


def default_profile() -> str:
    """The embedded default profile's name."""
    names = {n for n, _ in list_profiles()}
    for name in DEFAULT_PROFILES:
        if name in names:
            return name
    raise ProfileError(["no default profile found (looked for " + ", ".join(DEFAULT_PROFILES)
                        + ")"])


def load_profile(name_or_path: str | Path | None = None, *,
                 overrides: list[str] | None = None, plugins_dir: str | Path | None = None,
                 registry: Any = None) -> Profile:
    """Read and validate a profile.

    Args:
        name_or_path: a profile name or a ``.toml`` path; None = the embedded default.
        overrides: ``section.key=value`` strings (TOML values) applied before validation,
            e.g. ``mapper.eps_l=4``.
        plugins_dir: extra one-off plugin folder (when no ``registry`` is given).
        registry: the ``console.plugins.Registry`` to validate against (``teleop`` hands
            down the one it built); default: the one for ``plugins_dir``.

    Raises:
        ProfileError: with every ``FILE:LINE: message`` problem.
    """
    path = resolve(name_or_path if name_or_path is not None else default_profile())
    text = read_profile_text(path)
    return parse_profile(text, path=path, overrides=overrides, plugins_dir=plugins_dir,
                         registry=registry)


_TOML_LINE = re.compile(r"at line (\d+)")


def parse_profile(text: str, *, path: Path | None = None, name: str | None = None,
                  overrides: list[str] | None = None,
                  plugins_dir: str | Path | None = None, registry: Any = None) -> Profile:
    """Validate profile text (see ``load_profile``)."""
    label = str(path) if path else "<profile>"
    text = text.removeprefix("\ufeff")  # a UTF-8 byte-order mark, as Windows editors write
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = _TOML_LINE.search(str(exc))
        raise ProfileError([f"{label}:{m.group(1) if m else 1}: invalid TOML: {exc}"]) from None
    except RecursionError:
        raise ProfileError([f"{label}:{_deepest_line(text)}: arrays or tables nested too "
                            f"deeply to read"]) from None
    lines = _LineIndex(text)
    problems: list[str] = []
    overridden: dict[tuple[str, ...], str] = {}
    for item in overrides or []:
        key = _apply_override(data, item, problems)
        if key:
            overridden[key] = item
    if registry is None:
        from console.plugins import registry as load

        registry = load(plugins_dir)
    v = _Validator(label, lines, problems, registry, overridden)
    try:
        profile = v.profile(data, name or (path.stem if path else "profile"), path, text)
    except RecursionError:
        raise ProfileError([f"{label}:{_deepest_line(text)}: a value nested too deeply to "
                            f"check"]) from None
    if problems:
        raise ProfileError(sorted(problems, key=_line_of))
    assert profile is not None
    return profile


def _deepest_line(text: str) -> int:
    """The line where bracket nesting (``[``/``{``, strings not told apart) is deepest."""
    depth = best = 0
    line = best_line = 1
    for ch in text:
        if ch in "[{":
            depth += 1
            if depth > best:
                best, best_line = depth, line
        elif ch in "]}":
            depth -= 1
        elif ch == "\n":
            line += 1
    return best_line


def _line_of(problem: str) -> int:
    m = re.match(r".*?:(\d+): ", problem)
    return int(m.group(1)) if m else 0


def _apply_override(data: dict, item: str, problems: list[str]) -> tuple[str, ...]:
    """Apply one ``--set SECTION.KEY=VALUE``; the key path it set (() when refused)."""
    key, sep, raw = item.partition("=")
    parts = [p for p in key.strip().split(".") if p]
    if not sep or len(parts) < 2:
        problems.append(f"--set {item}: expected SECTION.KEY=VALUE (e.g. mapper.eps_l=4)")
        return ()
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    except RecursionError:
        problems.append(f"--set {item}: the value is nested too deeply to read")
        return ()
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            problems.append(f"--set {item}: {p} is not a section")
            return ()
    node[parts[-1]] = value
    return tuple(parts)


class _LineIndex:
    """Maps table paths and keys to line numbers in TOML text (1-based)."""

    _HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
    _KEY = re.compile(r"^\s*([A-Za-z0-9_\-\"'.]+)\s*=")

    def __init__(self, text: str) -> None:
        self.tables: dict[tuple[str, ...], int] = {}
        self.keys: dict[tuple[str, ...], int] = {}
        current: tuple[str, ...] = ()
        for n, line in enumerate(text.splitlines(), start=1):
            h = self._HEADER.match(line)
            if h:
                current = tuple(p.strip().strip("\"'") for p in h.group(1).split("."))
                self.tables.setdefault(current, n)
                continue
            k = self._KEY.match(line)
            if k:
                parts = tuple(p.strip().strip("\"'") for p in k.group(1).split("."))
                self.keys.setdefault(current + parts, n)

    def line(self, *path: str) -> int:
        """Line of a key or table, else of its nearest enclosing table, else 1."""
        p = tuple(path)
        while p:
            if p in self.keys:
                return self.keys[p]
            if p in self.tables:
                return self.tables[p]
            p = p[:-1]
        return 1


def _did_you_mean(word: str, choices: list[str]) -> str:
    hint = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f"; did you mean {hint[0]!r}?" if hint else ""


class _Validator:
    def __init__(self, label: str, lines: _LineIndex, problems: list[str],
                 registry: Any,
                 overridden: dict[tuple[str, ...], str] | None = None) -> None:
        self.label, self.lines, self.problems = label, lines, problems
        self.registry = registry
        self.overridden = overridden or {}

    def err(self, path: tuple[str, ...], message: str) -> None:
        """One problem at ``path``: ``--set ITEM: message`` when ``--set`` gave that value,
        else ``FILE:LINE: message``."""
        item = self.overridden.get(path)
        if item is not None:
            self.problems.append(f"--set {item}: {message}")
        else:
            self.problems.append(f"{self.label}:{self.lines.line(*path)}: {message}")

    def profile(self, data: dict, name: str, path: Path | None, text: str) -> Profile | None:
        for key in data:
            if key not in ALL_SECTIONS:
                self.err((key,), f"unknown section [{key}]{_did_you_mean(key, ALL_SECTIONS)}"
                         f" (sections: {', '.join(ALL_SECTIONS)})")
        fixed = {s: self.options((s,), self.table(data, s), opts)
                 for s, opts in FIXED_SECTIONS.items()}
        for key, msg in contradictions(fixed["safety"]):
            self.err(("safety", key), msg)
        inputs = self.multi(data, "input")
        if not isinstance(data.get("input"), dict) or not data["input"]:
            self.err(("input",), "at least one input source is needed: a table [input.<role>] "
                     "with plugin = \"...\"")
        specs: dict[str, Any] = {}  # section -> PluginSpec (None only with a problem)
        for section in PLUGIN_SECTIONS:
            if section not in data:
                self.err((), f"missing section [{section}] (with plugin = \"...\")")
                continue
            specs[section] = self.plugin_spec((section,), self.table(data, section), section)
        feedback = self.multi(data, "feedback")
        ui = self.table(data, "ui")
        keys = ui.pop("keys", {}) if isinstance(ui.get("keys", {}), dict) else {}
        if "keys" in ui:
            self.err(("ui", "keys"), "[ui.keys] must be a table of binding = \"key\"")
            ui.pop("keys")
        ui_opts = self.options(("ui",), ui, UI_OPTIONS)
        ui_keys = {**DEFAULT_KEYS, **self.scale_keys(specs.get("mapper"))}
        for bid, key in keys.items():
            if bid not in ui_keys:
                self.err(("ui", "keys", bid), f"unknown binding {bid!r}"
                         f"{_did_you_mean(bid, list(ui_keys))} (bindings: "
                         f"{', '.join(ui_keys)})")
            elif not isinstance(key, str) or not key:
                self.err(("ui", "keys", bid), f"ui.keys.{bid} must be a key name string")
            else:
                ui_keys[bid] = key
        if len(set(ui_keys.values())) != len(ui_keys):
            dup = sorted(k for k in set(ui_keys.values()) if list(ui_keys.values()).count(k) > 1)
            self.err(("ui", "keys"), f"key {dup[0]!r} is bound twice in [ui.keys]")
        if self.problems:
            return None
        return Profile(name=name, path=path, text=text, inputs=inputs, mapper=specs["mapper"],
                       backend=specs["backend"], task=specs["task"], feedback=feedback,
                       safety=SafetyConfig.from_options(fixed["safety"]), engine=fixed["engine"],
                       operator=fixed["operator"], ui=ui_opts, ui_keys=ui_keys,
                       plugins_dir=self.registry.plugins_dir)

    def scale_keys(self, mapper: PluginSpec | None) -> dict[str, str]:
        """The mapper's scale bindings (``ScaleSpec.bindings``), by its declarations."""
        if mapper is None:
            return {}
        try:
            cls = self.registry.get("mapper", mapper.plugin)
        except PluginError:
            return {}
        return {bid: key for spec in getattr(cls, "scale_specs", ())
                for bid, key in spec.bindings().items()}

    def table(self, data: dict, section: str) -> dict:
        value = data.get(section, {})
        if not isinstance(value, dict):
            self.err((section,), f"{section} must be a table [{section}]")
            return {}
        return copy.deepcopy(value)

    def multi(self, data: dict, section: str) -> dict[str, PluginSpec]:
        out: dict[str, PluginSpec] = {}
        for role, table in self.table(data, section).items():
            if not isinstance(table, dict):
                self.err((section, role), f"{section}.{role} must be a table [{section}.{role}]"
                         f" with plugin = \"...\"")
                continue
            spec = self.plugin_spec((section, role), table, section)
            if spec is not None:
                out[role] = spec
        return out

    def plugin_spec(self, path: tuple[str, ...], table: dict, kind: str) -> PluginSpec | None:
        where = "[" + ".".join(path) + "]"
        name = table.pop("plugin", None)
        if not isinstance(name, str) or not name:
            self.err(path, f"{where} needs plugin = \"<name>\" (available {kind}s: "
                     f"{', '.join(self.registry.names(kind))})")
            return None
        try:
            cls = self.registry.get(kind, name)
        except PluginError as exc:
            hint = _did_you_mean(name, self.registry.names(kind))
            self.err(path + ("plugin",), f"{where} plugin: {exc}{hint}")
            return None
        before = len(self.problems)
        options = self.options(path, table, cls.options, owner=name)
        if len(self.problems) == before:  # cross-option checks see only valid values
            self.cross_check(path, cls, options)
        return PluginSpec(name, options)

    def cross_check(self, path: tuple[str, ...], cls: Any, options: dict[str, Any]) -> None:
        """Run the plugin's ``validate``; a message ``"<option>: why"`` goes to that key."""
        where = "[" + ".".join(path) + "]"
        try:
            messages = list(cls.validate(dict(options)))
        except Exception as exc:  # a broken plugin is one line, not a traceback
            self.err(path, f"{where} plugin {cls.name!r}: validate raised "
                     f"{type(exc).__name__}: {exc}")
            return
        names = {o.name for o in cls.options}
        for message in messages:
            key = str(message).partition(":")[0].strip()
            at = path + (key,) if key in names else path
            self.err(at, f"{'.'.join(path)}.{message}" if key in names else f"{where} {message}")

    def options(self, path: tuple[str, ...], table: dict, declared: tuple[Option, ...] | Any,
                owner: str | None = None) -> dict[str, Any]:
        by_name = {o.name: o for o in declared}
        where = "[" + ".".join(path) + "]"
        out = {o.name: o.default for o in declared}
        for key, value in table.items():
            option = by_name.get(key)
            if option is None:
                valid = list(by_name) + (["plugin"] if owner else [])
                self.err(path + (key,), f"unknown key {key!r} in {where}"
                         f"{_did_you_mean(key, valid)} (valid: {', '.join(valid) or 'none'})")
                continue
            problem = check_value(option, value)
            if problem:
                self.err(path + (key,), f"{'.'.join(path)}.{key}: {problem}")
            else:
                out[key] = float(value) if option.type == "float" else value
        return out


def check_value(option: Option, value: Any) -> str:
    """Why ``value`` is not acceptable for ``option`` ("" when it is)."""
    t = option.type
    if t == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"expected a number, got {type(value).__name__} {value!r}"
        if not math.isfinite(value):
            return f"must be finite, got {value}"
        return _bounds(option, float(value))
    if t == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            return f"expected an integer, got {type(value).__name__} {value!r}"
        return _bounds(option, value)
    if t == "bool":
        return "" if isinstance(value, bool) else f"expected true or false, got {value!r}"
    if t == "str":
        if not isinstance(value, str):
            return f"expected a string, got {type(value).__name__} {value!r}"
        if option.choices and value not in option.choices:
            return (f"{value!r} is not one of {', '.join(option.choices)}"
                    f"{_did_you_mean(value, list(option.choices))}")
        return ""
    if t == "floats":
        if not isinstance(value, list):
            return f"expected a list of numbers, got {type(value).__name__}"
        if option.length is not None and len(value) != option.length:
            return f"expected {option.length} numbers, got {len(value)}"
        for x in value:
            problem = check_value(replace(option, type="float"), x)
            if problem:
                return problem
        return ""
    return f"option type {t!r} is not supported"


def _bounds(option: Option, value: float) -> str:
    if option.min is not None and value < option.min:
        return f"{value} is below the minimum {option.min}"
    if option.max is not None and value > option.max:
        return f"{value} is above the maximum {option.max}"
    return ""
