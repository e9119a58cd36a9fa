"""The scales panel's view: what the profile's mapper declares (``Mapper.scale_specs``)."""

from __future__ import annotations

from dataclasses import dataclass

from rich.text import Text

from console.scales import ScaleSpec
from console.types import Snapshot


@dataclass(frozen=True, slots=True)
class ScalesView:
    """The active scale factors in display order, with their mapper's declarations."""

    scales: tuple[tuple[str, float], ...] = ()
    specs: tuple[ScaleSpec, ...] = ()
    mode: str = ""
    """The active mode (named beside a ``per_mode`` scale)."""

    @classmethod
    def from_snapshot(cls, snap: Snapshot) -> ScalesView:
        """The scales panel's view of ``snap``."""
        return cls(tuple(snap.scales), tuple(snap.scale_specs), snap.mode)


def _mode_prefix(view: ScalesView, spec: ScaleSpec | None) -> str:
    """``"fine "`` before a scale whose value is the active mode's ("" otherwise)."""
    return f"{view.mode.lower()} " if spec is not None and spec.per_mode and view.mode else ""


def _fmt_scale(value: float) -> str:
    return f"{value:g}" if abs(value) >= 0.01 else f"{value:.3g}"


def _key_text(key: str) -> str:
    """A Textual key name as the terminal shows it (``left_square_bracket`` -> ``[``)."""
    from textual.keys import format_key

    return format_key(key)


def render_scales(view: ScalesView, show_keys: bool = True) -> Text:
    """Each scale ``label = value``; a declared ratio as ``a : b = va : vb (qa : qb)``
    with the order written out; a per-mode scale named with the active mode; then
    (``show_keys``) the keys that edit them."""
    text = Text()
    scales = dict(view.scales)
    if not scales:
        text.append("no scale factors", style="dim")
        return text
    specs = {s.name: s for s in view.specs}
    lines: list[Text] = []
    in_ratio: set[str] = set()
    for name, _ in view.scales:
        a = specs.get(name)
        b = specs.get(a.ratio_with) if a is not None and a.ratio_with else None
        if a is None or b is None or b.name not in scales:
            continue
        in_ratio |= {a.name, b.name}
        line = Text()
        line.append(f"{_mode_prefix(view, a)}{a.label} : {b.label} = ", style="dim")
        line.append(f"{_fmt_scale(scales[a.name])} : {_fmt_scale(scales[b.name])}",
                    style="bold")
        if a.quantity and b.quantity:
            line.append(f"  ({a.quantity} : {b.quantity})", style="dim")
        lines.append(line)
    for name, value in view.scales:
        if name in in_ratio:
            continue
        line = Text()
        spec = specs.get(name)
        line.append(f"{_mode_prefix(view, spec)}{spec.label if spec else name} = ", style="dim")
        line.append(_fmt_scale(value), style="bold")
        lines.append(line)
    keys = [f"{_key_text(s.key_down)} {_key_text(s.key_up)} {s.label}" for s in view.specs
            if show_keys and s.name in scales and s.key_down and s.key_up]
    text.append(Text("   ").join(lines))
    if keys:
        text.append("\n")
        text.append("   ".join(keys), style="dim")
    return text
