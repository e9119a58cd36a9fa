"""Plugin manager: entry points, one-off files, allow/block lists, and a typed facade.

First-party plugins are found exactly like third-party ones: through the ``teleop``
entry-point group. ``TELEOP_LOAD_PLUGINS`` (comma-separated entry-point names) is an
allow-list, ``TELEOP_DISABLE_PLUGINS`` a block-list; ``plugins_dir`` loads every
``*.py`` in a folder. A broken plugin package is a warning and is skipped, unless a
profile asks for something it would have provided: then ``Registry.get`` raises an error
naming the package and its import error. Two classes registering one name is an error.

``teleop`` builds one ``Registry`` in ``cli.main`` (``registry(plugins_dir)``) and hands it
down; a registry remembers its ``plugins_dir`` so a profile loaded with it, and the engine
process started for that profile, load the same plugins.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import traceback
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

import pluggy

from console import hookspecs
from console.errors import PluginError
from console.interfaces import (
    KINDS,
    InputSource,
    Mapper,
    Option,
    Plugin,
    Task,
)
from console.scales import specs_problem

GROUP = "teleop"
HOOKS = {
    "input": "register_input_sources",
    "mapper": "register_mappers",
    "backend": "register_robot_backends",
    "task": "register_tasks",
    "feedback": "register_feedback_sinks",
}


@dataclass(frozen=True)
class PluginInfo:
    """One registered plugin class and where it came from."""

    kind: str
    name: str
    cls: type[Plugin]
    package: str

    def to_dict(self) -> dict[str, Any]:
        """The ``teleop plugins --json`` row."""
        return {
            "kind": self.kind,
            "name": self.name,
            "description": self.cls.description,
            "package": self.package,
            "options": [o.to_dict() for o in self.cls.options],
        }


@dataclass
class Registry:
    """Every plugin class by kind and name, plus what failed to load."""

    plugins: dict[str, dict[str, PluginInfo]] = field(
        default_factory=lambda: {k: {} for k in KINDS})
    failures: dict[str, str] = field(default_factory=dict)
    """Package -> one-line import error, for packages that were skipped."""
    commands: dict[str, tuple[str, Any, Any, str]] = field(default_factory=dict)
    """Subcommand name -> (help, configure(parser), run(args) -> int, package)."""
    pm: pluggy.PluginManager | None = None
    plugins_dir: str | None = None
    """The one-off plugin folder this registry loaded (None: entry points only)."""

    def get_input_source(self, name: str) -> type[InputSource]:
        """The ``InputSource`` class registered as ``name``."""
        return self.get("input", name)  # type: ignore[return-value]

    def get_mapper(self, name: str) -> type[Mapper]:
        """The ``Mapper`` class registered as ``name``."""
        return self.get("mapper", name)  # type: ignore[return-value]

    def get_task(self, name: str) -> type[Task]:
        """The ``Task`` class registered as ``name``."""
        return self.get("task", name)  # type: ignore[return-value]

    def warnings(self) -> list[str]:
        """One line per plugin package that was skipped (for stderr)."""
        return [f"warning: plugin package {p!r} skipped: {e}" for p, e in self.failures.items()]

    def infos(self) -> list[PluginInfo]:
        """All plugins, by kind then name."""
        return [self.plugins[k][n] for k in KINDS for n in sorted(self.plugins[k])]

    def names(self, kind: str) -> list[str]:
        """Registered names of one kind, sorted."""
        return sorted(self.plugins[kind])

    def get(self, kind: str, name: str) -> type[Plugin]:
        """The class registered as ``name``; a clear error naming the choices if none."""
        if kind not in self.plugins:
            raise PluginError(f"unknown plugin kind {kind!r}; kinds: {', '.join(KINDS)}")
        info = self.plugins[kind].get(name)
        if info is not None:
            return info.cls
        msg = f"no {kind} plugin named {name!r}; available: {', '.join(self.names(kind)) or 'none'}"
        if self.failures:
            broken = "; ".join(f"package {p!r} failed to load: {e}"
                               for p, e in self.failures.items())
            msg += f" ({broken})"
        raise PluginError(msg)

    def _add(self, kind: str, cls: Any, package: str) -> None:
        base = KINDS[kind]
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise PluginError(f"{package}: {cls!r} registered as {kind} is not a {base.__name__}")
        if not cls.name or not cls.description:
            raise PluginError(f"{package}: {cls.__name__} must declare a name and a description")
        if not all(isinstance(o, Option) for o in cls.options):
            raise PluginError(f"{package}: {cls.__name__}.options must be Option instances")
        if kind == "mapper" and (problem := specs_problem(cls.scale_specs)):  # type: ignore[attr-defined]
            raise PluginError(f"{package}: {cls.__name__}: {problem}")
        old = self.plugins[kind].get(cls.name)
        if old is not None and old.cls is not cls:
            raise PluginError(
                f"duplicate {kind} plugin name {cls.name!r}: registered by {old.package!r} "
                f"({old.cls.__module__}.{old.cls.__qualname__}) and by {package!r} "
                f"({cls.__module__}.{cls.__qualname__})")
        self.plugins[kind][cls.name] = PluginInfo(kind, cls.name, cls, package)


def _add_command(reg: Registry, name: str, help: str, configure: Any, run: Any,
                 package: str) -> None:
    if name in reg.commands:
        raise PluginError(f"duplicate command {name!r}: registered by {reg.commands[name][3]!r} "
                          f"and by {package!r}")
    reg.commands[name] = (help, configure, run, package)


def _env_list(var: str) -> set[str] | None:
    raw = os.environ.get(var)
    if raw is None:
        return None
    return {p.strip() for p in raw.split(",") if p.strip()}


def _short(exc: BaseException) -> str:
    return "".join(traceback.format_exception_only(type(exc), exc)).strip().splitlines()[-1]


def load(plugins_dir: str | Path | None = None) -> Registry:
    """Discover and register every enabled plugin.

    Args:
        plugins_dir: a folder of one-off ``*.py`` plugin modules (optional).

    Raises:
        PluginError: a duplicate name or a misdeclared class.
    """
    pm = pluggy.PluginManager(GROUP)
    pm.add_hookspecs(hookspecs)
    reg = Registry(pm=pm, plugins_dir=None if plugins_dir is None
                   else str(Path(plugins_dir).resolve()))
    allow = _env_list("TELEOP_LOAD_PLUGINS")
    block = _env_list("TELEOP_DISABLE_PLUGINS") or set()
    modules: list[tuple[str, Any]] = []
    for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name):
        label = ep.dist.name + ":" + ep.name if ep.dist else ep.name
        if (allow is not None and ep.name not in allow) or ep.name in block:
            continue
        try:
            modules.append((ep.name, ep.load()))
        except (Exception, SystemExit) as exc:  # a broken package is skipped, and remembered
            reg.failures[ep.name] = f"{label}: {_short(exc)}"
    if plugins_dir is not None:
        folder = Path(plugins_dir)
        if not folder.is_dir():
            raise PluginError(f"--plugins-dir {folder}: not a directory")
        for path in sorted(folder.glob("*.py")):
            name = f"teleop_local_{path.stem}"
            try:
                spec = importlib.util.spec_from_file_location(name, path)
                assert spec and spec.loader
                module = importlib.util.module_from_spec(spec)
                sys.modules[name] = module
                spec.loader.exec_module(module)
                modules.append((str(path), module))
            except (Exception, SystemExit) as exc:
                reg.failures[str(path)] = f"{path}: {_short(exc)}"
    for package, module in modules:
        try:
            pm.register(module, name=package)
        except ValueError:  # the same module twice (e.g. a file also on an entry point)
            continue
        for impl in pm.hook.register_cli_commands.get_hookimpls():
            if impl.plugin is module:
                try:
                    impl.function(register=lambda name, help, configure, run, p=package:
                                  _add_command(reg, name, help, configure, run, p))
                except PluginError:
                    raise
                except (Exception, SystemExit) as exc:  # a broken hook: the package is skipped
                    reg.failures[package] = (f"{package}: register_cli_commands raised "
                                             f"{_short(exc)}")
        for kind, hook in HOOKS.items():
            impls = [i for i in getattr(pm.hook, hook).get_hookimpls() if i.plugin is module]
            for impl in impls:
                try:
                    impl.function(register=lambda cls, k=kind, p=package: reg._add(k, cls, p))
                except PluginError:
                    raise
                except (Exception, SystemExit) as exc:
                    reg.failures[package] = f"{package}: {hook} raised {_short(exc)}"
    return reg


_cached: dict[str, Registry] = {}


def registry(plugins_dir: str | Path | None = None) -> Registry:
    """The process-wide registry (loaded once per ``plugins_dir``, as an absolute path)."""
    key = str(Path(plugins_dir).resolve()) if plugins_dir else ""
    if key not in _cached:
        _cached[key] = load(plugins_dir)
    return _cached[key]

