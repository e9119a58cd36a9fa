"""Write ``docs/foxglove/teleop.json``, the Foxglove layout for teleop-console recordings and
live streams, with foxglove-sdk's layout builder (``foxglove.layouts``):

    python docs/foxglove/make_layout.py

3D view (display frame ``base``: arm, scene, force arrow, operator frames), the contact
force against the 40 N gate and the 70 N stop (``/robot/force``), the Log panel (``/log``),
the mode's transitions (``/mode/state``) and the joint positions.
"""

from __future__ import annotations

from pathlib import Path

import foxglove.layouts as fl

OUT = Path(__file__).resolve().parent / "teleop.json"


def layout() -> fl.Layout:
    three_d = fl.ThreeDeePanel(title="Arm and scene", config=fl.ThreeDeeConfig(
        follow_tf="base", topics={t: fl.BaseRendererSceneUpdateTopicSettings(visible=True)
                                  for t in ("/scene", "/scene/force")}))
    title = "Contact force (N): gate 40 N per axis, stop 70 N"
    force = fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value="/robot/force.norm", label="|F|"),
               fl.PlotSeries(value="/robot/force.max_axis", label="max |F_i|"),
               fl.PlotSeries(value="/robot/force.gate_n", label="gate 40 N", color="#f28c28",
                             line_style="dashed"),
               fl.PlotSeries(value="/robot/force.stop_n", label="stop 70 N", color="#d62728",
                             line_style="dashed")],
        min_y_value=0.0, show_legend=True))
    log = fl.LogPanel(config=fl.LogConfig(topic_to_render="/log"))
    modes = fl.StateTransitionsPanel(config=fl.StateTransitionsConfig(
        paths=[fl.StateTransitionsSeries(value="/mode/state.mode", label="mode")]))
    joints = fl.PlotPanel(title="Joints (rad)", config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"/robot/joint_states.position[{i}]", label=f"q{i + 1}")
               for i in range(6)], show_legend=True))
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=force), fl.SplitItem(content=modes, proportion=0.5),
        fl.SplitItem(content=joints), fl.SplitItem(content=log)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=three_d), fl.SplitItem(proportion=2, content=right)]))


def layout_json() -> str:
    import json

    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


if __name__ == "__main__":
    OUT.write_text(layout_json())
    print(f"wrote {OUT}")
