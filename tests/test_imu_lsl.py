"""imu-lsl against real pylsl outlets on this machine (loopback-only LSL configuration)."""

from __future__ import annotations

import threading
import time
import uuid

import numpy as np
import pytest


@pytest.fixture(scope="module", autouse=True)
def _loopback_lsl():
    # liblsl reads LSLAPICFG once, when this process first uses LSL (here: an outlet)
    from teleop_imu.lsl import keep_lsl_local

    keep_lsl_local()
    yield


def _wait(pred, timeout=5.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        out = pred()
        if out:
            return out
        time.sleep(0.005)
    return None


class Pusher:
    """A real LSL outlet streaming IMU rows from a thread at ~100 Hz.

    ``channels``: the ``<desc><channels>`` entries (label, type, unit, object) or None;
    ``clock_offset_s`` is added to ``local_clock()`` in each stamp (a foreign clock).
    """

    def __init__(self, name: str, channels: int = 21, desc=None, source_id: str = "",
                 clock_offset_s: float = 0.0) -> None:
        import pylsl

        self.info = pylsl.StreamInfo(name, "MoCap", channels, 100.0, "float32",
                                     source_id or uuid.uuid4().hex)
        if desc is not None:
            chans = self.info.desc().append_child("channels")
            for entry in desc:
                ch = chans.append_child("channel")
                for key, value in entry.items():
                    if value:
                        ch.append_child_value(key, value)
        self.outlet = pylsl.StreamOutlet(self.info)
        self.clock_offset_s = clock_offset_s
        self.row = [0.0] * channels
        self.running = threading.Event()
        self.running.set()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self):
        import pylsl

        while not self.stop.is_set():
            if self.running.is_set():
                self.outlet.push_sample(self.row, pylsl.local_clock() + self.clock_offset_s)
            time.sleep(0.01)

    def close(self):
        self.stop.set()
        self.thread.join(2.0)
        del self.outlet


TELEOP_DESC = [{"label": f"{seg}_{c}", "type": t, "unit": u, "object": seg}
               for seg in ("pelvis", "upper_arm", "forearm")
               for c, t, u in (("qw", "OrientationA", "normalized"),
                               ("qx", "OrientationB", "normalized"),
                               ("qy", "OrientationC", "normalized"),
                               ("qz", "OrientationD", "normalized"),
                               ("gx", "AngularVelocityX", "rad/s"),
                               ("gy", "AngularVelocityY", "rad/s"),
                               ("gz", "AngularVelocityZ", "rad/s"))]
"""The ``teleop`` layout described in XDF MoCap metadata."""


def _reading():
    from teleop_imu import body

    theta = np.array([0.1, -0.4, 0.2, -1.1, 0.3])
    return body.imu_readings(theta, np.array([0.2, -0.1, 0.3, 0.5, 0.0]), 0.4, 0.1,
                             body.NOMINAL_MOUNT)


def test_live_stream_markers_loss_and_reacquire():
    import pylsl
    from teleop_imu.lsl import ImuLslSource, pack_channels

    from console import ModeEvent, PluginContext

    tag = uuid.uuid4().hex[:8]
    pusher = Pusher(f"imu-{tag}", desc=TELEOP_DESC)
    minfo = pylsl.StreamInfo(f"btn-{tag}", "Markers", 1, 0, "string", uuid.uuid4().hex)
    marker = pylsl.StreamOutlet(minfo)
    quat, gyro = _reading()
    pusher.row = pack_channels(quat, gyro)
    src = ImuLslSource({"stream": f"imu-{tag}", "marker_stream": f"btn-{tag}"},
                       PluginContext(role="arm"))
    try:
        src.open()
        src.open()
        t0 = time.monotonic()
        sample = _wait(lambda: src.read(time.monotonic_ns()), 8.0)
        assert sample is not None, src.health(time.monotonic_ns())
        assert time.monotonic() - t0 < 8.0
        assert sample.kind == "imu" and sample.valid and sample.source == "arm"
        np.testing.assert_allclose(sample.values["quat"], quat, atol=1e-6)   # float32 channels
        np.testing.assert_allclose(sample.values["gyro"], gyro, atol=1e-6)
        # button
        _wait(lambda: src._mthread is not None and src._mthread.is_alive(), 1.0)
        time.sleep(0.3)
        marker.push_sample(["GRIPPER_CLOSE"])
        got = _wait(lambda: (s := src.read(time.monotonic_ns())) is not None and s.events and s)
        assert got and got.events == (ModeEvent.GRIPPER_CLOSE,)
        # rate and health
        time.sleep(1.1)
        h = src.health(time.monotonic_ns())
        assert h.connected and 60.0 <= h.rate_hz <= 130.0, h
        # unnormalised quaternion -> invalid at the edge
        bad = quat.copy()
        bad[1] *= 1.01
        pusher.row = pack_channels(bad, gyro)
        s = _wait(lambda: (x := src.read(time.monotonic_ns())) is not None and not x.valid and x)
        assert s and "upper-arm quaternion not unit norm" in s.reason
        # sensor loss -> no samples, disconnected; reacquire -> samples again
        pusher.row = pack_channels(quat, gyro)
        pusher.running.clear()
        lost = _wait(lambda: not src.health(time.monotonic_ns()).connected, 3.0)
        assert lost
        assert src.read(time.monotonic_ns()) is None
        pusher.running.set()
        back = _wait(lambda: src.read(time.monotonic_ns()), 5.0)
        assert back is not None and back.valid
        assert _wait(lambda: src.health(time.monotonic_ns()).connected, 2.0)
    finally:
        src.close()
        src.close()
        pusher.close()


def test_wrong_channel_count_is_reported():
    from teleop_imu.lsl import ImuLslSource

    from console import PluginContext

    tag = uuid.uuid4().hex[:8]
    pusher = Pusher(f"imu-{tag}", channels=12)
    src = ImuLslSource({"stream": f"imu-{tag}", "marker_stream": "", "layout": "teleop"},
                       PluginContext(role="arm"))
    try:
        src.open()
        err = _wait(lambda: "12 channels, expected 21" in src.health(0).error, 5.0)
        assert err, src.health(0)
        assert src.read(time.monotonic_ns()) is None
    finally:
        src.close()
        pusher.close()


@pytest.mark.timing
def test_absent_stream_does_not_block():
    from teleop_imu.lsl import ImuLslSource

    from console import PluginContext

    src = ImuLslSource({"stream": "no-such-imu-" + uuid.uuid4().hex[:6], "marker_stream": ""},
                       PluginContext(role="arm"))
    t0 = time.monotonic()
    src.open()
    assert src.read(time.monotonic_ns()) is None
    h = src.health(time.monotonic_ns())
    assert not h.connected
    src.close()
    assert time.monotonic() - t0 < 2.0


# ------------------------------------------------------------------ layouts of real apps

def _desc(order, gyro_unit="rad/s", extra=(), segments=("pelvis", "upper_arm", "forearm"),
          objects=True):
    """XDF MoCap ``<channels>`` for ``order`` (per sensor, components) plus ``extra``
    channels (label, type, unit) after each sensor; ``objects`` False leaves ``<object>``
    out (a one-sensor stream)."""
    types = {"qw": "OrientationA", "qx": "OrientationB", "qy": "OrientationC",
             "qz": "OrientationD", "gx": "AngularVelocityX", "gy": "AngularVelocityY",
             "gz": "AngularVelocityZ"}
    out = []
    for seg in segments:
        for c in order:
            out.append({"label": f"{seg}_{c}", "type": types[c],
                        "unit": gyro_unit if c[0] == "g" else "normalized",
                        "object": seg if objects else ""})
        out += [{"label": f"{seg}_{lab}", "type": t, "unit": u, "object": seg if objects else ""}
                for lab, t, u in extra]
    return out


def _row(quat, gyro, order, gyro_scale=1.0, extra=0):
    """One stream row for ``order`` (gyro divided by ``gyro_scale``), ``extra`` zeros after
    each sensor."""
    comps = {"qw": 0, "qx": 1, "qy": 2, "qz": 3}
    row = []
    for q, g in zip(quat, gyro, strict=True):
        for c in order:
            row.append(q[comps[c]] if c[0] == "q" else g["xyz".index(c[1])] / gyro_scale)
        row += [0.25] * extra
    return row


XYZW = ("qx", "qy", "qz", "qw", "gx", "gy", "gz")


def _first_sample(src, timeout=8.0):
    return _wait(lambda: src.read(time.monotonic_ns()), timeout)


def test_metadata_layouts_are_read_by_channel_type_and_unit():
    """Each layout a stream can describe in XDF MoCap metadata: this project's order,
    scalar last, gyro in deg/s, and a shuffled order among position/confidence channels.
    The mapper gets the true orientation (within float32, 1e-6) and the gyro in rad/s."""
    from teleop_imu.lsl import ImuLslSource

    from console import PluginContext

    quat, gyro = _reading()
    shuffled = ("gz", "qy", "gx", "qw", "gy", "qz", "qx")
    pos = (("px", "PositionX", "meters"), ("py", "PositionY", "meters"),
           ("conf", "Confidence", "normalized"))
    cases = {
        "teleop": (_desc(("qw", "qx", "qy", "qz", "gx", "gy", "gz")),
                   _row(quat, gyro, ("qw", "qx", "qy", "qz", "gx", "gy", "gz"))),
        "xyzw": (_desc(XYZW), _row(quat, gyro, XYZW)),
        "deg/s": (_desc(XYZW, gyro_unit="deg/s"), _row(quat, gyro, XYZW, np.pi / 180)),
        "shuffled": (_desc(shuffled, extra=pos), _row(quat, gyro, shuffled, extra=3)),
    }
    tag = uuid.uuid4().hex[:8]
    pushers, sources = {}, {}
    try:
        for case, (desc, row) in cases.items():
            name = f"imu-{case.replace('/', '')}-{tag}"
            pushers[case] = Pusher(name, channels=len(desc), desc=desc)
            pushers[case].row = row
            sources[case] = ImuLslSource({"stream": name, "marker_stream": ""},
                                         PluginContext(role="arm"))
            sources[case].open()
        for case, src in sources.items():
            s = _first_sample(src)
            assert s is not None, (case, src.health(time.monotonic_ns()))
            assert s.valid, (case, s.reason)
            np.testing.assert_allclose(s.values["quat"], quat, atol=1e-6, err_msg=case)
            np.testing.assert_allclose(s.values["gyro"], gyro, atol=1e-6, err_msg=case)
            h = src.health(time.monotonic_ns())
            assert h.error == "" and h.connected, (case, h)
            assert "time correction" in h.note and "ms old" in h.note, (case, h)
            assert src.stream_layouts()[f"imu-{case.replace('/', '')}-{tag}"].startswith(
                "metadata: "), case
        assert sources["xyzw"].stream_layouts()[f"imu-xyzw-{tag}"].split()[1:5] == [
            "pelvis.qx", "pelvis.qy", "pelvis.qz", "pelvis.qw"]
    finally:
        for src in sources.values():
            src.close()
        for p in pushers.values():
            p.close()


def test_scalar_last_without_metadata_is_refused_unless_declared_xyzw(tmp_path):
    """Yost's LSL app: 21 channels, x y z w, no metadata. Read as is it would be 180° off;
    it is refused until the profile says ``layout = "xyzw"`` (or ``yost``); what is
    recorded is the true orientation, scalar first."""
    from teleop_imu.lsl import ImuLslSource

    from console import PluginContext
    from console.recording import Recorder, open_reader

    quat, gyro = _reading()
    tag = uuid.uuid4().hex[:8]
    pusher = Pusher(f"yost-{tag}")
    pusher.row = _row(quat, gyro, XYZW)
    plain = ImuLslSource({"stream": f"yost-{tag}", "marker_stream": ""}, PluginContext(role="arm"))
    declared = {lay: ImuLslSource({"stream": f"yost-{tag}", "marker_stream": "", "layout": lay},
                                  PluginContext(role="arm")) for lay in ("xyzw", "yost")}
    try:
        for src in (plain, *declared.values()):
            src.open()
        err = _wait(lambda: "refused" in plain.health(0).error, 8.0) and plain.health(0).error
        assert err == (f"LSL stream 'yost-{tag}' refused: 21 channels without <desc><channels> "
                       "metadata; declare the layout (layout = teleop | xyzw | yost | map)"), err
        got = {}
        for lay, src in declared.items():
            s = got[lay] = _first_sample(src)
            assert s is not None and s.valid, (lay, src.health(0))
            np.testing.assert_allclose(s.values["quat"], quat, atol=1e-6, err_msg=lay)
            np.testing.assert_allclose(s.values["gyro"], gyro, atol=1e-6, err_msg=lay)
        rec = Recorder(tmp_path / "imu.mcap", metadata={"profile": "imu-lsl", "seed": 0})
        rec.log_sample(got["xyzw"], 2_000_000)
        rec.close()
        [(_, back)] = open_reader(tmp_path / "imu.mcap").samples("arm")
        np.testing.assert_allclose(back.values["quat"], quat, atol=1e-6)
        np.testing.assert_allclose(back.values["gyro"], gyro, atol=1e-6)
        assert plain.read(time.monotonic_ns()) is None
        assert not plain.health(0).connected
    finally:
        for src in (plain, *declared.values()):
            src.close()
        pusher.close()


def test_metadata_that_contradicts_the_layout_or_lacks_a_unit_is_refused():
    from teleop_imu.lsl import ImuLslSource

    from console import PluginContext

    quat, gyro = _reading()
    tag = uuid.uuid4().hex[:8]
    no_unit = _desc(XYZW)
    no_unit[4]["unit"] = ""
    no_segment = _desc(XYZW)
    no_segment[8]["object"] = "left_shin"
    streams = {"contra": _desc(XYZW), "nounit": no_unit, "noseg": no_segment}
    pushers = {k: Pusher(f"{k}-{tag}", desc=d) for k, d in streams.items()}
    for p in pushers.values():
        p.row = _row(quat, gyro, XYZW)
    srcs = {
        "contra": ImuLslSource({"stream": f"contra-{tag}", "marker_stream": "",
                                "layout": "teleop"}, PluginContext(role="arm")),
        "nounit": ImuLslSource({"stream": f"nounit-{tag}", "marker_stream": ""},
                               PluginContext(role="arm")),
        "noseg": ImuLslSource({"stream": f"noseg-{tag}", "marker_stream": ""},
                              PluginContext(role="arm")),
    }
    want = {
        "contra": f"LSL stream 'contra-{tag}' refused: layout 'teleop' puts pelvis.qw on "
                  "channel 0, the stream's metadata on channel 3 ('pelvis_qw', OrientationA); "
                  "channel 0 is 'pelvis_qx' (OrientationB)",
        "nounit": f"LSL stream 'nounit-{tag}' refused: channel 4 'pelvis_gx' "
                  "(AngularVelocityX): unit '' is not rad/s or deg/s",
        "noseg": f"LSL stream 'noseg-{tag}' refused: channel 8 'upper_arm_qy' (OrientationC): "
                 "body segment 'left_shin' (<object>) is not one of pelvis, upper_arm, forearm",
    }
    try:
        for src in srcs.values():
            src.open()
        for k, src in srcs.items():
            err = _wait(lambda src=src: "refused" in src.health(0).error, 8.0) and \
                src.health(0).error
            assert err == want[k], (k, err)
            assert src.read(time.monotonic_ns()) is None
    finally:
        for src in srcs.values():
            src.close()
        for p in pushers.values():
            p.close()


def test_a_foreign_clock_is_a_health_error_naming_the_offset():
    """A stream stamped with the sensor's own clock (4,355 s behind LSL's): the operator
    reads why, instead of a silent STALE; the sample carries its true (huge) age."""
    from teleop_imu.lsl import ImuLslSource

    from console import PluginContext

    quat, gyro = _reading()
    tag = uuid.uuid4().hex[:8]
    pusher = Pusher(f"clock-{tag}", desc=TELEOP_DESC, clock_offset_s=-4355.0)
    pusher.row = _row(quat, gyro, ("qw", "qx", "qy", "qz", "gx", "gy", "gz"))
    src = ImuLslSource({"stream": f"clock-{tag}", "marker_stream": ""},
                       PluginContext(role="arm", profile={"safety": {"input_timeout_s": 0.1}}))
    try:
        src.open()
        s = _first_sample(src)
        assert s is not None, src.health(0)
        np.testing.assert_allclose(s.values["quat"], quat, atol=1e-6)
        assert 4354.0 < (time.monotonic_ns() - s.t_ns) * 1e-9 < 4356.5
        h = src.health(time.monotonic_ns())
        assert h.error.startswith(f"LSL stream 'clock-{tag}' stamps are +4355."), h
        assert h.error.endswith(" s off this machine's LSL clock after time correction (more "
                                "than input_timeout_s 0.1 s): the outlet does not stamp with "
                                "LSL's local_clock()"), h
        assert h.note == ""
        # the outlet fixes its clock: the error clears
        pusher.clock_offset_s = 0.0
        assert _wait(lambda: src.health(time.monotonic_ns()).error == "", 3.0), src.health(0)
    finally:
        src.close()
        pusher.close()


def test_one_stream_per_sensor_by_name_or_source_id():
    """Apps that open one outlet per sensor: ``streams`` names each segment's stream by
    its name or its source_id; one stream has metadata without <object>, the others none
    (declared ``teleop``, 7 channels each) — here all declared, one checked against its
    metadata."""
    from teleop_imu.lsl import ImuLslSource

    from console import PluginContext

    quat, gyro = _reading()
    tag = uuid.uuid4().hex[:8]
    order = ("qw", "qx", "qy", "qz", "gx", "gy", "gz")
    segs = ("pelvis", "upper_arm", "forearm")
    pushers = [
        Pusher(f"dot-pelvis-{tag}", channels=7,
               desc=_desc(order, segments=("pelvis",), objects=False)),
        Pusher(f"dot-b-{tag}", channels=7, source_id=f"serial-{tag}-UA"),
        Pusher(f"dot-forearm-{tag}", channels=7),
    ]
    for i, p in enumerate(pushers):
        p.row = _row(quat[i:i + 1], gyro[i:i + 1], order)
    streams = f"pelvis=dot-pelvis-{tag}, upper_arm=serial-{tag}-UA, forearm=dot-forearm-{tag}"
    src = ImuLslSource({"streams": streams, "marker_stream": "", "layout": "teleop"},
                       PluginContext(role="arm"))
    try:
        src.open()
        s = _first_sample(src)
        assert s is not None, src.health(0)
        assert s.valid, s.reason
        np.testing.assert_allclose(s.values["quat"], quat, atol=1e-6)
        np.testing.assert_allclose(s.values["gyro"], gyro, atol=1e-6)
        assert set(src.stream_layouts()) == {f"dot-pelvis-{tag}", f"serial-{tag}-UA",
                                             f"dot-forearm-{tag}"}
        assert src.stream_layouts()[f"serial-{tag}-UA"] == (
            "teleop: upper_arm.qw upper_arm.qx upper_arm.qy upper_arm.qz upper_arm.gx "
            "upper_arm.gy upper_arm.gz")
        # each stream is read as the segment ``streams`` names it for, in the body's order
        read_as = {key: {ch.partition(".")[0] for ch in text.split()[1:]}
                   for key, text in src.stream_layouts().items()}
        assert [read_as[key] for key in (f"dot-pelvis-{tag}", f"serial-{tag}-UA",
                                         f"dot-forearm-{tag}")] == [{seg} for seg in segs]
        assert _wait(lambda: src.health(time.monotonic_ns()).note, 3.0)
        # one sensor lost: no samples, disconnected
        pushers[1].running.clear()
        assert _wait(lambda: not src.health(time.monotonic_ns()).connected, 3.0)
        assert _wait(lambda: src.read(time.monotonic_ns()) is None, 1.0)
    finally:
        src.close()
        for p in pushers:
            p.close()


PROFILE_WITH_LAYOUT = """
[operator]
name = "imu-live"

[input.arm]
plugin = "imu-lsl"
layout = "{layout}"

[mapper]
plugin = "cwr"

[backend]
plugin = "mujoco"

[task]
plugin = "pick-place"
"""


def test_option_checks_name_the_field(tmp_path):
    from teleop_imu.lsl import ImuLslSource

    from console import ProfileError, load_profile

    def opts(**kw):
        return {**{o.name: o.default for o in ImuLslSource.options}, **kw}

    assert ImuLslSource.validate(opts()) == []
    assert ImuLslSource.validate(opts(layout="map")) == [
        "channel_map: layout = map needs a channel_map"]
    assert ImuLslSource.validate(opts(channel_map="pelvis.qw")) == [
        "channel_map: read only with layout = map, not 'metadata'"]
    assert ImuLslSource.validate(opts(streams="pelvis=a, forearm=b")) == [
        "streams: no stream for upper_arm"]
    assert ImuLslSource.validate(opts(streams="hip=a")) == [
        "streams: 'hip=a' is not SEGMENT=STREAM with SEGMENT one of pelvis, upper_arm, "
        "forearm"]
    path = tmp_path / "imu.toml"
    path.write_text(PROFILE_WITH_LAYOUT.format(layout="map"))
    with pytest.raises(ProfileError) as err:
        load_profile(path)
    assert "channel_map: layout = map needs a channel_map" in str(err.value)
    path.write_text(PROFILE_WITH_LAYOUT.format(layout="wxyz"))
    with pytest.raises(ProfileError) as err:
        load_profile(path)
    assert "wxyz" in str(err.value) and "xyzw" in str(err.value)


def test_the_bridge_example_republishes_yost_for_the_default_layout():
    """docs/examples/imu_lsl_bridge.py, run as the docs say, between a Yost-like outlet
    (scalar last, no metadata, sensor clock) and ``imu-lsl`` with its defaults."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from teleop_imu.lsl import ImuLslSource

    from console import PluginContext

    root = Path(__file__).resolve().parents[1]
    quat, gyro = _reading()
    tag = uuid.uuid4().hex[:8]
    yost = Pusher(f"YostSens-{tag}", clock_offset_s=-4355.0)
    yost.row = _row(quat, gyro, XYZW)
    bridge = subprocess.Popen(
        [sys.executable, str(root / "docs" / "examples" / "imu_lsl_bridge.py"),
         "--input", f"YostSens-{tag}", "--output", f"teleop-imu-{tag}", "--seconds", "30"],
        env={**os.environ}, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    src = ImuLslSource({"stream": f"teleop-imu-{tag}", "marker_stream": ""},
                       PluginContext(role="arm"))
    try:
        assert bridge.stdout.readline().strip() == "ready"
        src.open()
        s = _first_sample(src, 10.0)
        assert s is not None, src.health(0)
        assert s.valid, s.reason
        np.testing.assert_allclose(s.values["quat"], quat, atol=1e-6)
        np.testing.assert_allclose(s.values["gyro"], gyro, atol=1e-6)
        assert src.stream_layouts()[f"teleop-imu-{tag}"].startswith(
            "metadata: pelvis.qw pelvis.qx pelvis.qy pelvis.qz pelvis.gx")
        h = _wait(lambda: (x := src.health(time.monotonic_ns())).note and x, 3.0)
        assert h and h.error == "" and h.connected, src.health(time.monotonic_ns())
    finally:
        src.close()
        bridge.kill()
        bridge.wait()
        yost.close()
