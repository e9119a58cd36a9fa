"""The ``passthrough`` mapper: forwards an EEF-motion sample's twist in every motion mode."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from console import Command, Mapper, Mode, Option, RobotState, Sample, ScaleSpec

MOVING = frozenset({Mode.COARSE, Mode.FINE, Mode.SINGLE_AXIS, Mode.ROTATION})
_ZERO6 = np.zeros(6)


class PassthroughMapper(Mapper):
    """Samples of kind ``eef`` carry ``twist`` (6,) ``[ω, v]`` at the TCP in B (rad/s, m/s)
    and optionally ``gripper`` (1,) closure 0..1; they pass through unchanged, scaled by
    ``scale``, in COARSE, FINE, SINGLE_AXIS and ROTATION; every other mode holds still."""

    name = "passthrough"
    description = "forward an EEF twist from an oracle, script or keyboard source unchanged"
    scale_specs = (ScaleSpec("scale", "scale", "twist", step=0.5, min=0.0, max=10.0),)
    """Shown on the dashboard; no keys (set it with ``--set mapper.scale=…``)."""
    options = (Option("scale", "float", 1.0, "gain on the incoming twist (1)", min=0.0, max=10.0),)

    _last: tuple[Sample, Mode, float, Command] | None = None
    """The previous call's sample, mode, scale and result: a source slower than the tick
    leaves its newest sample in place for several ticks, and the command is a function of
    those three alone (commands are immutable)."""

    def reset(self, state: RobotState) -> None:
        """Nothing to re-anchor: the twist is already relative."""

    def map(self, samples: Mapping[str, Sample], mode: Mode, state: RobotState,
            dt: float) -> Command:
        for sample in samples.values():
            if sample.kind == "eef":
                break
        else:
            return Command.hold()
        scale = self.opts["scale"]
        last = self._last
        if last is not None and last[0] is sample and last[1] is mode and last[2] == scale:
            return last[3]
        cmd = self._map(sample, mode, scale)
        self._last = (sample, mode, scale, cmd)
        return cmd

    def _map(self, sample: Sample, mode: Mode, scale: float) -> Command:
        twist = np.asarray(sample.values.get("twist", _ZERO6), dtype=float)
        grip = sample.values.get("gripper")
        gripper = None if grip is None else float(np.asarray(grip).reshape(-1)[0])
        if twist.shape != (6,) or not math.isfinite(sum(twist.tolist())):
            return Command.hold()
        if gripper is not None and not math.isfinite(gripper):
            gripper = None
        if mode not in MOVING:
            return Command.hold(gripper)
        return Command(twist * scale, gripper)

    def scales(self) -> dict[str, float]:
        return {"scale": self.opts["scale"]}

    def set_scale(self, name: str, value: float) -> None:
        if name != "scale":
            raise ValueError(f"passthrough has no scale {name!r}; scales: scale")
        if not np.isfinite(value) or not 0.0 <= value <= 10.0:
            raise ValueError(f"scale {value} is outside [0, 10]")
        self.opts["scale"] = float(value)
