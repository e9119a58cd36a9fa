"""What a mapper declares about its run-time scale factors (``Mapper.scale_specs``).

The core knows no scale by name: the dashboard's scale keys, its scales panel and a
profile's ``[ui.keys]`` bindings all come from the profile's mapper's declarations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ScaleSpec:
    """One scale factor a mapper exposes through ``scales()`` / ``set_scale``.

    Attributes:
        name: the key in ``Mapper.scales()`` and ``set_scale`` (e.g. ``"eps_l"``).
        label: how the dashboard writes it (the only place its notation lives).
        quantity: what it scales, written beside a ratio (e.g. ``"linear"``).
        unit: the value's unit ("" when dimensionless).
        step: what a key press adds or takes away, when there is no ``ladder``.
        ladder: the values a key press steps through, ascending (empty: use ``step``).
        min, max: keys keep the value within these (inclusive).
        key_down, key_up: default keys (Textual key names; "" for none); a profile's
            ``[ui.keys]`` remaps them as ``<name>_down`` / ``<name>_up``.
        ratio_with: the scale shown after this one as ``label : label`` ("" for none).
        per_mode: the mapper keeps a value per mode and reports the active mode's (the
            dashboard names the mode beside it: ``fine s = 0.05``).
    """

    name: str
    label: str
    quantity: str = ""
    unit: str = ""
    step: float = 1.0
    ladder: tuple[float, ...] = ()
    min: float = 0.0
    max: float = math.inf
    key_down: str = ""
    key_up: str = ""
    ratio_with: str = ""
    per_mode: bool = False

    def stepped(self, value: float, direction: int) -> float:
        """The value one key press up (+1) or down (−1) from ``value``.

        On a ladder: the next rung strictly above / below ``value`` (off-ladder values
        snap to it; the ends hold). Otherwise: the rounded value ± ``step``, clamped to
        ``[min, max]``.
        """
        if direction not in (-1, 1):
            raise ValueError(f"direction must be -1 or +1, got {direction!r}")
        if self.ladder:
            if direction > 0:
                above = [v for v in self.ladder if v > value * (1 + 1e-9)]
                return above[0] if above else self.ladder[-1]
            below = [v for v in self.ladder if v < value * (1 - 1e-9)]
            return below[-1] if below else self.ladder[0]
        return min(self.max, max(self.min, round(value / self.step) * self.step
                                 + direction * self.step))

    def bindings(self) -> dict[str, str]:
        """Binding id -> default key of this scale's keys (none without keys)."""
        return {f"{self.name}_{d}": k for d, k in (("down", self.key_down),
                                                    ("up", self.key_up)) if k}


def specs_problem(specs: Any) -> str:
    """Why ``specs`` is no valid ``scale_specs`` declaration ("" when it is)."""
    if not isinstance(specs, tuple | list) or not all(isinstance(s, ScaleSpec) for s in specs):
        return "scale_specs must be a tuple of console.ScaleSpec"
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        return f"scale_specs declares a name twice: {names}"
    for s in specs:
        if not s.name or not s.label:
            return "every ScaleSpec needs a name and a label"
        if list(s.ladder) != sorted(s.ladder) or not (s.ladder or s.step > 0):
            return f"scale {s.name}: the ladder must ascend, or the step be > 0"
        if s.ratio_with and s.ratio_with not in names:
            return f"scale {s.name}: ratio_with {s.ratio_with!r} is not declared"
    return ""


def ratio_notation(specs: Any) -> str:
    """The first declared ratio as ``"label:label"`` (e.g. ``"ε_l:ε_a"``), "" for none:
    what the numbers of a ``scale_label()`` such as ``"5:4"`` mean, in order."""
    names = {s.name: s for s in specs}
    for s in specs:
        if s.ratio_with in names:
            return f"{s.label}:{names[s.ratio_with].label}"
    return ""
