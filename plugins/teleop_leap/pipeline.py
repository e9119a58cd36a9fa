"""From tracking frames to samples: left-hand gestures (debounced) and right-hand motion.

Samples of kind ``"hands"`` carry these ``values`` (all in the Leap frame ``L``, SI):

==================  =======  =========================================================
key                 shape    meaning
==================  =======  =========================================================
``right_present``   ()       1.0 when the right hand (the positioner) is tracked, else 0.0
``right_palm``      (3,)     right palm position in ``L`` (m); only when present
``right_quat``      (4,)     right palm orientation ``R_LH`` as ``[w, x, y, z]``; only
                             when present (``H``: x = fingers, z = palm normal)
``left_present``    ()       1.0 when the left hand (the commander) is tracked
``left_angles``     (5,)     left-hand bending angles thumb..pinky (rad); only when present
``truth``           (3,)     simulated sources only: the true right palm position (m)
``target``          (3,)     simulated sources only: the operator's current aim (m, in B)
==================  =======  =========================================================

``t_ns`` is the time the right hand's motion was last acquired, so while the right hand
is lost the sample ages and the governor reports STALE_INPUT; after ``stop_on_loss_s``
without a right hand the source emits STOP once, so the operator must engage (START)
again after reacquiring. ``events`` carry the debounced gesture events; ``gesture`` the
``GestureReading`` of the newest frame: when the left hand is tracked without finger
joints, label 0 named ``NO_FINGER_DATA``; with ``hint_after_s`` (``leap-ws``:
``REJECTED_HINT_S``), when a tracked left hand has had every frame rejected that long and
none was ever accepted, label 0 named ``ENROLL_HINT`` until one is.

Debouncing: a label acts after it has been the classifier's label for
``debounce_frames`` consecutive frames, once per run of that label; 0 (rejected) never
acts. The single-axis gesture is held: SINGLE_AXIS_HELD when it acts,
SINGLE_AXIS_RELEASED once another label (0 included) has held ``debounce_frames`` frames
or the left hand is lost.
"""

from __future__ import annotations

import math

import numpy as np

from console import GestureReading, ModeEvent, Sample, SampleBounds, quat_from_matrix
from teleop_leap.features import bending_angles
from teleop_leap.gestures import GestureClassifier
from teleop_leap.hand import Gesture
from teleop_leap.protocol import HandFrame

GESTURE_EVENTS: dict[int, ModeEvent] = {
    Gesture.TASK_START: ModeEvent.START,
    Gesture.TASK_STOP: ModeEvent.STOP,
    Gesture.CLUTCH: ModeEvent.CLUTCH,
    Gesture.START_REPRODUCTION: ModeEvent.REPRODUCE,
    Gesture.COARSE: ModeEvent.COARSE,
    Gesture.FINE: ModeEvent.FINE,
    Gesture.SINGLE_AXIS: ModeEvent.SINGLE_AXIS_HELD,
    Gesture.OPEN_GRIPPER: ModeEvent.GRIPPER_OPEN,
    Gesture.CLOSE_GRIPPER: ModeEvent.GRIPPER_CLOSE,
    Gesture.ROTATION: ModeEvent.ROTATION,
}
"""Gesture id (Table 1) -> the mode event it triggers."""
NO_FINGER_DATA = "no finger data"
"""The gesture reading's name while the left hand comes without usable finger joints."""
REJECTED_HINT_S = 10.0
"""Every frame of a tracked left hand rejected this long (s), none ever accepted: the model
does not fit this operator's hand, and the reading says so (``ENROLL_HINT``)."""
ENROLL_HINT = ("every gesture rejected for 10 s: record your own with "
               "`teleop gestures enroll --profile PROFILE`")
"""The gesture reading's name after ``REJECTED_HINT_S`` of rejections."""
HELD_RELEASE: dict[int, ModeEvent] = {Gesture.SINGLE_AXIS: ModeEvent.SINGLE_AXIS_RELEASED}
"""Held gestures and the event their release triggers."""
EVENT_GESTURES: dict[ModeEvent, int] = {v: k for k, v in GESTURE_EVENTS.items()}

TRACKING_RANGE_M = 1.2
"""A palm coordinate farther than this from the sensor (m, in ``L``) is not a hand the
sensor saw: the longest documented tracking range of the devices serving this protocol is
1.1 m (Ultraleap Leap Motion Controller 2, 10–110 cm; the original controller 80 cm since
the Orion software, 60 cm before), plus 0.1 m."""
MAX_HAND_SPEED = 10.0
"""The fastest palm a person makes (m/s): fast aimed reaches peak at 1–2 m/s, Olympic
boxers' punches average 9.1 m/s (Walilko, Viano & Bir 2005, Br J Sports Med 39:710).
Frames read 2 ms apart in engine time that were captured 9 ms apart (WebSocket jitter)
show 4.5× the true speed, so a 2 m/s reach still passes; a 0.1 m tracking jump between
two frames at 110 Hz (11 m/s) does not."""
HANDS_BOUNDS = SampleBounds(
    ranges={"right_present": (0.0, 1.0), "left_present": (0.0, 1.0),
            "right_palm": (-TRACKING_RANGE_M, TRACKING_RANGE_M),
            "truth": (-TRACKING_RANGE_M, TRACKING_RANGE_M),
            "left_angles": (0.0, np.pi), "target": (-5.0, 5.0)},
    unit_quaternions=("right_quat",),
    max_rate={"right_palm": MAX_HAND_SPEED},
    shapes={"right_present": (), "left_present": (), "right_palm": (3,), "right_quat": (4,),
            "left_angles": (5,), "truth": (3,), "target": (3,)})
"""The physical range of the ``hands`` samples above (``InputSource.bounds``)."""


class Debouncer:
    """Consecutive-frame debouncing of classifier labels into mode events."""

    def __init__(self, frames: int) -> None:
        if frames < 1:
            raise ValueError(f"debounce_frames must be ≥ 1, got {frames}")
        self.frames = int(frames)
        self.label = 0
        self.count = 0
        self.held: int | None = None

    def update(self, label: int) -> list[ModeEvent]:
        """Feed one frame's label; return the events that act on this frame."""
        if label == self.label:
            self.count += 1
        else:
            self.label, self.count = int(label), 1
        events: list[ModeEvent] = []
        if self.held is not None and label != self.held and self.count == self.frames:
            events.append(HELD_RELEASE[self.held])
            self.held = None
        if label != 0 and self.count == self.frames and label in GESTURE_EVENTS:
            events.append(GESTURE_EVENTS[label])
            if label in HELD_RELEASE:
                self.held = label
        return events

    def lost(self) -> list[ModeEvent]:
        """The hand disappeared: release a held gesture, restart counting."""
        events = [HELD_RELEASE[self.held]] if self.held is not None else []
        self.held = None
        self.label, self.count = 0, 0
        return events


class HandPipeline:
    """Classifies the left hand, debounces, and packs both hands into a ``Sample``.

    Args:
        classifier: the gesture model.
        debounce_frames: consecutive frames before a label acts.
        role: the source's role name (``Sample.source``).
        stop_on_loss_s: right hand lost this long -> one STOP event (s).
        positioning: the right hand drives motion; False = a gesture-only commander
            (hybrid scheme): samples are stamped now, ``motion=False``, no STOP on loss.
        hint_after_s: a tracked left hand none of whose frames was ever accepted this long
            (s) -> the reading is named ``ENROLL_HINT``; None = never (simulated hands,
            which the shipped model was trained on).
    """

    def __init__(self, classifier: GestureClassifier, debounce_frames: int, role: str,
                 stop_on_loss_s: float = 0.5, positioning: bool = True,
                 hint_after_s: float | None = None) -> None:
        self.positioning = positioning
        self.hint_after_s = hint_after_s
        self.classifier = classifier
        self.debouncer = Debouncer(debounce_frames)
        self.role = role
        self.stop_on_loss_s = float(stop_on_loss_s)
        self.right_ns: int | None = None
        self.lost_since: int | None = None
        self.stopped_for_loss = False
        self.left_seen = False
        self.rejected_since: int | None = None
        self.accepted = False  # the model accepted a frame of this hand
        self.frames = 0
        self.event_log: list[tuple[int, ModeEvent]] = []

    def reset_clock(self, t_ns: int) -> None:
        """No motion acquired yet: samples are stale from ``t_ns`` on."""
        self.right_ns = None
        self.lost_since = t_ns

    def hint_due(self, t_ns: int) -> bool:
        """The tracked left hand has had every frame rejected for ``hint_after_s`` and none
        was ever accepted (once the model fits this hand, a rest, rejected too, is no sign
        that it does not)."""
        if self.hint_after_s is None or self.accepted or self.rejected_since is None:
            return False
        return (t_ns - self.rejected_since) * 1e-9 >= self.hint_after_s

    def process(self, t_ns: int, frame: HandFrame,
                extra: dict[str, np.ndarray] | None = None) -> Sample:
        """One tracking frame at engine time ``t_ns`` -> the sample to publish."""
        self.frames += 1
        values: dict[str, np.ndarray] = {}
        events: list[ModeEvent] = []
        reading = None
        left = frame.left
        if left is not None and left.joints is not None:
            angles = bending_angles(left.joints)
            label, ll = self.classifier.classify(angles)
            events += self.debouncer.update(label)
            if label:
                self.rejected_since, self.accepted = None, True
            elif self.rejected_since is None:
                self.rejected_since = t_ns
            p0 = self.classifier.p0
            assert p0 is not None  # a trained classifier has its threshold
            reading = GestureReading(label, ENROLL_HINT if self.hint_due(t_ns) else
                                     self.classifier.name(label), ll, float(p0),
                                     self.debouncer.count if label else 0,
                                     self.debouncer.frames)
            values["left_present"] = np.array(1.0)
            values["left_angles"] = angles
            self.left_seen = True
        else:
            if self.left_seen:
                events += self.debouncer.lost()
            self.left_seen = False
            self.rejected_since = None
            values["left_present"] = np.array(0.0)
            if left is not None:
                reading = GestureReading(0, NO_FINGER_DATA, math.nan,
                                         float(self.classifier.p0 or math.nan), 0,
                                         self.debouncer.frames)
        right = frame.right
        if right is not None:
            self.right_ns = t_ns
            self.lost_since = None
            self.stopped_for_loss = False
            values["right_present"] = np.array(1.0)
            values["right_palm"] = np.asarray(right.palm, dtype=float)
            values["right_quat"] = quat_from_matrix(right.rotation)
        else:
            values["right_present"] = np.array(0.0)
            if self.lost_since is None:
                self.lost_since = t_ns
            if (self.positioning and not self.stopped_for_loss and self.right_ns is not None
                    and (t_ns - self.lost_since) * 1e-9 >= self.stop_on_loss_s):
                events.append(ModeEvent.STOP)
                self.stopped_for_loss = True
        if extra:
            values.update(extra)
        for ev in events:
            self.event_log.append((t_ns, ev))
        if not self.positioning:
            return Sample(int(t_ns), self.role, "hands", values, tuple(events), True, "",
                          reading, motion=False)
        stamp = self.right_ns if self.right_ns is not None else (
            (self.lost_since if self.lost_since is not None else t_ns) - 10**9)
        return Sample(max(0, int(stamp)), self.role, "hands", values, tuple(events), True, "",
                      reading)
