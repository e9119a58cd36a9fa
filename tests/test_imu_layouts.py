"""teleop_imu.layouts: the channel map of a stream from its XDF metadata or as declared."""

from __future__ import annotations

import math

import numpy as np
import pytest
from teleop_imu.layouts import LayoutError, declared, resolve

SEGS = ("pelvis", "upper_arm", "forearm")


def _xml(entries) -> str:
    chans = "".join("<channel>" + "".join(f"<{k}>{v}</{k}>" for k, v in e.items() if v)
                    + "</channel>" for e in entries)
    return f"<info><name>x</name><desc><channels>{chans}</channels></desc></info>"


def _entries(order, unit="rad/s", segments=SEGS):
    types = {"qw": "OrientationA", "qx": "OrientationB", "qy": "OrientationC",
             "qz": "OrientationD", "gx": "AngularVelocityX", "gy": "AngularVelocityY",
             "gz": "AngularVelocityZ"}
    return [{"label": f"{s}_{c}", "type": types[c], "unit": unit if c[0] == "g" else "",
             "object": s} for s in segments for c in order]


def test_an_explicit_channel_map_with_ignored_channels_and_deg_s():
    words = []
    for s in SEGS:
        words += [f"{s}.qz", "-", f"{s}.qw", f"{s}.qx", f"{s}.qy", f"{s}.gz", f"{s}.gy",
                  f"{s}.gx"]
    lay = declared("map", 24, channel_map=", ".join(words), gyro_unit="deg/s")
    row = np.arange(24, dtype=float)
    got = lay.split(row)
    np.testing.assert_array_equal(got["upper_arm"][0], [10, 11, 12, 8])
    np.testing.assert_allclose(got["forearm"][1], np.array([23, 22, 21]) * math.pi / 180)
    assert lay.describe().split()[:3] == ["pelvis.qz", "-", "pelvis.qw"]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"name": "teleop", "count": 18}, "18 channels, expected 21 for layout 'teleop' "
                                      "(3 x qw qx qy qz gx gy gz)"),
    ({"name": "map", "count": 2, "channel_map": "pelvis.qw pelvis.qw"},
     "channels 0 and 1 are both pelvis.qw"),
    ({"name": "map", "count": 1, "channel_map": "hip.qw"},
     "channel_map entry 'hip.qw' is not SEGMENT.COMPONENT"),
    ({"name": "map", "count": 2, "channel_map": "pelvis.qw"},
     "channel_map names 1 channels, the stream has 2"),
    ({"name": "map", "count": 1, "channel_map": "pelvis.qw"},
     "no channel for pelvis.qx, pelvis.qy, pelvis.qz, pelvis.gx"),
])
def test_declared_layouts_that_do_not_fit_say_why(kwargs, message):
    with pytest.raises(LayoutError, match=message.replace("(", r"\(").replace(")", r"\)")):
        declared(**kwargs)


def test_metadata_problems_show_what_was_found():
    order = ("qw", "qx", "qy", "qz", "gx", "gy", "gz")
    with pytest.raises(LayoutError, match="the metadata describes 21 channels, the stream "
                                          "has 22"):
        resolve("metadata", 22, _xml(_entries(order)))
    eeg = [{"label": f"C{i}", "type": "EEG", "unit": "microvolts"} for i in range(21)]
    with pytest.raises(LayoutError, match=r"no Orientation/AngularVelocity channel types in "
                                          r"the metadata \(types found: EEG\)"):
        resolve("metadata", 21, _xml(eeg))
    quats_only = _entries(("qw", "qx", "qy", "qz"))
    with pytest.raises(LayoutError, match="no channel for pelvis.gx, pelvis.gy, pelvis.gz"):
        resolve("metadata", 12, _xml(quats_only))
    mixed = _entries(order)
    mixed[5]["unit"] = "deg/s"
    with pytest.raises(LayoutError, match="channel 5 'pelvis_gy' .*unit 'deg/s' differs from "
                                          "the other pelvis gyro channels"):
        resolve("metadata", 21, _xml(mixed))
    deg = _entries(order, unit="deg/s")
    with pytest.raises(LayoutError, match="layout 'teleop' reads the pelvis gyro in rad/s, "
                                          "the stream's metadata says 'deg/s'"):
        resolve("teleop", 21, _xml(deg))
    assert resolve("teleop", 21, _xml(_entries(order))).name == "teleop"
    assert resolve("xyzw", 21, "<info><desc/></info>").name == "xyzw"
