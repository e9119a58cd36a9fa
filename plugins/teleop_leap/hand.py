"""A parametric synthetic hand, the gesture library and pose generators (DESIGN.md §9, §11).

Hand model. Frame ``H`` at the wrist centre: ``x`` toward the fingers (Leap
``direction``), ``z`` the palm normal (out of the palm, Leap ``palmNormal``), ``y = z × x``.
Each finger is a planar chain in the plane spanned by its pointing direction ``u`` and
``z``; a flexion ``ψ`` turns a bone to ``d(ψ) = cos ψ · u + sin ψ · z`` (curling toward the
palm). Bones follow Leap's layout (metacarpal, proximal, intermediate, distal); the thumb
has a zero-length metacarpal, exactly as the Leap service reports it. Bone lengths are
fractions of the hand length (wrist crease to middle fingertip), after Buchholz et al.
(1992), with a per-person proportion jitter, so four hand sizes are four hand shapes.

Gesture library (the paper's Table 1 semantics; its Figure 7 is not available, so these
finger poses are our choice). ``S`` = finger straight, ``B`` = finger curled (PIP ≈ 95°,
DIP ≈ 62°; thumb IP ≈ 70°), order thumb, index, middle, ring, pinky:

====  ======================  ========  ============================
 id   meaning                 fingers   hand shape
====  ======================  ========  ============================
  1   task start              S S S S S open palm
  2   task stop               B B B B B fist
  3   clutch                  B S S B B "V" (index + middle)
  4   start reproduction      S B B B S "shaka" (thumb + pinky)
  5   coarse                  B S B B B point (index)
  6   fine                    S S B B B "L" (thumb + index)
  7   single axis (held)      B S S S B "three" (index, middle, ring)
  8   open gripper            B B S S S "OK" (thumb and index curled)
  9   close gripper           S B B B B thumb up
 10   rotation                B S B B S "horns" (index + pinky)
====  ======================  ========  ============================

Every pair differs by at least one finger swinging fully between ``S`` and ``B``
(≈ 120° of bending angle). The *rest* pose (label 0) is a relaxed half-curled hand,
fingers increasingly flexed from index to pinky, and is not a gesture. *Transition
poses* are the poses between two gestures while at least one changing finger is mid-way
(in the middle third of its travel): fingers move with staggered onsets and minimum-jerk profiles.

Angles in radians, lengths in metres. Pure NumPy; randomness only from the generators
passed in.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from teleop_leap.features import bending_angles

D2R = np.pi / 180.0

GESTURES: dict[int, tuple[str, str]] = {
    1: ("task start", "SSSSS"),
    2: ("task stop", "BBBBB"),
    3: ("clutch", "BSSBB"),
    4: ("start reproduction", "SBBBS"),
    5: ("coarse", "BSBBB"),
    6: ("fine", "SSBBB"),
    7: ("single axis", "BSSSB"),
    8: ("open gripper", "BBSSS"),
    9: ("close gripper", "SBBBB"),
    10: ("rotation", "BSBBS"),
}
"""Gesture id -> (name, finger pattern thumb..pinky)."""

GESTURE_NAMES: dict[int, str] = {k: v[0] for k, v in GESTURES.items()}
REST = 0
"""Label of the relaxed, non-gesture hand."""


class Gesture(enum.IntEnum):
    """The gesture ids of ``GESTURES`` by name (Table 1); each is its int label."""

    TASK_START = 1
    TASK_STOP = 2
    CLUTCH = 3
    START_REPRODUCTION = 4
    COARSE = 5
    FINE = 6
    SINGLE_AXIS = 7
    OPEN_GRIPPER = 8
    CLOSE_GRIPPER = 9
    ROTATION = 10

# Bone lengths as fractions of hand length: metacarpal, proximal, intermediate, distal.
_BONE_FRACTIONS = np.array([
    [0.000, 0.251, 0.196, 0.158],  # thumb (Leap: zero metacarpal)
    [0.374, 0.246, 0.143, 0.097],  # index
    [0.373, 0.265, 0.170, 0.108],  # middle
    [0.336, 0.244, 0.165, 0.107],  # ring
    [0.295, 0.204, 0.117, 0.093],  # pinky
])
# Finger bases (carpometacarpal) in H as fractions of hand length: x, radial offset, z.
_BASES = np.array([
    [0.05, 0.07, 0.03],
    [0.00, 0.055, 0.0],
    [0.00, 0.018, 0.0],
    [0.00, -0.018, 0.0],
    [0.00, -0.050, 0.0],
])
_SPLAY = np.array([45.0, 6.0, 0.0, -6.0, -12.0]) * D2R  # in-plane pointing angle (radial +)
_THUMB_TILT = 35.0 * D2R  # thumb direction tilted toward the palm side

# Nominal flexions (deg) per finger state: [first, second, third] joint of the chain
# (fingers: MCP, PIP, DIP; thumb: CMC, MCP, IP).
_FINGER_S = np.array([8.0, 6.0, 4.0])
_FINGER_B = np.array([65.0, 95.0, 62.0])
_THUMB_S = np.array([0.0, 4.0, 4.0])
_THUMB_B = np.array([30.0, 50.0, 85.0])
_REST = np.array([
    [10.0, 20.0, 28.0],
    [22.0, 36.0, 24.0],
    [25.0, 42.0, 28.0],
    [28.0, 48.0, 32.0],
    [30.0, 54.0, 36.0],
])


def nominal_flex(label: int) -> np.ndarray:
    """Nominal joint flexions ``(5, 3)`` (rad) of gesture ``label`` (0 = rest)."""
    if label == REST:
        return _REST * D2R
    if label not in GESTURES:
        raise ValueError(f"unknown gesture {label}; gestures are 0 (rest) and 1..10")
    pattern = GESTURES[label][1]
    out = np.empty((5, 3))
    for i, state in enumerate(pattern):
        if i == 0:
            out[i] = _THUMB_S if state == "S" else _THUMB_B
        else:
            out[i] = _FINGER_S if state == "S" else _FINGER_B
    return out * D2R


_CURLED = np.vstack([_THUMB_B, np.tile(_FINGER_B, (4, 1))]) * D2R
POSE_LABELS = tuple(range(0, 11))
NOMINAL = np.stack([nominal_flex(k) for k in POSE_LABELS])
"""``(11, 5, 3)`` nominal flexions by label (0 = rest)."""


@dataclass(frozen=True)
class HandShape:
    """The geometry of one hand.

    Attributes:
        length_m: hand length, wrist crease to middle fingertip (m).
        bones: ``(5, 4)`` bone lengths (m), Leap order metacarpal..distal, thumb..pinky.
        bases: ``(5, 3)`` finger base positions in ``H`` (m), radial axis already signed.
        handedness: ``"left"`` or ``"right"``.
    """

    length_m: float
    bones: np.ndarray
    bases: np.ndarray
    handedness: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "_frames", _finger_frames(self.handedness))

    @property
    def frames(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-finger pointing direction ``u`` and curl direction ``n`` in ``H``, (5, 3) each."""
        return self._frames  # type: ignore[attr-defined]


def hand_shape(length_m: float, handedness: str = "left",
               rng: np.random.Generator | None = None,
               proportion_sd: float = 0.04) -> HandShape:
    """A hand of the given length with per-person proportion jitter.

    Args:
        length_m: hand length (m), typically 0.16–0.22.
        handedness: ``"left"`` or ``"right"`` (mirrors the radial side).
        rng: jitter source (None = exact textbook proportions).
        proportion_sd: relative standard deviation of each bone length.
    """
    if handedness not in ("left", "right"):
        raise ValueError(f"handedness must be 'left' or 'right', got {handedness!r}")
    if not 0.05 < length_m < 0.4:
        raise ValueError(f"hand length {length_m} m is not a human hand (0.05–0.4 m)")
    frac = _BONE_FRACTIONS.copy()
    if rng is not None:
        frac *= np.exp(rng.normal(0.0, proportion_sd, frac.shape))
    radial = 1.0 if handedness == "left" else -1.0
    bases = _BASES * length_m
    bases[:, 1] *= radial
    return HandShape(float(length_m), frac * length_m, bases, handedness)


@dataclass(frozen=True)
class HandStyle:
    """A person's hand and how they form each pose.

    Attributes:
        shape: the hand geometry.
        offsets: ``(11, 5, 3)`` per-pose, per-finger, per-joint flexion offsets (rad) from
            the nominal pose (each person curls a little differently).
        rep_sd: how differently the person forms the pose each time they form it: one
            offset per repetition (rad, 1 s.d. per joint).
        frame_sd: per-frame flexion jitter of a straight finger (rad, 1 s.d.); a curled
            finger varies ``curl_sd`` more (how tightly it is curled varies frame to frame).
        noise_m: tracking noise on each joint position (m, 1 s.d.).
    """

    shape: HandShape
    offsets: np.ndarray
    rep_sd: float = 3.0 * D2R
    frame_sd: float = 2.0 * D2R
    curl_sd: float = 3.0 * D2R
    noise_m: float = 1.0e-3


def person(length_m: float, rng: np.random.Generator, handedness: str = "left",
           style_sd: float = 3.0 * D2R) -> HandStyle:
    """A simulated person: a jittered hand of ``length_m`` and their pose offsets."""
    shape = hand_shape(length_m, handedness, rng)
    offsets = rng.normal(0.0, style_sd, (len(POSE_LABELS), 5, 3))
    return HandStyle(shape, offsets)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _finger_frames(handedness: str) -> tuple[np.ndarray, np.ndarray]:
    radial = 1.0 if handedness == "left" else -1.0
    u = np.zeros((5, 3))
    u[:, 0] = np.cos(_SPLAY)
    u[:, 1] = radial * np.sin(_SPLAY)
    n = np.tile([0.0, 0.0, 1.0], (5, 1))
    # thumb: tilted toward the palm side, curling across the palm toward the ulnar side
    u[0] = _unit_rows(u[0] + np.array([0.0, 0.0, np.tan(_THUMB_TILT)]))
    n0 = np.array([0.0, -radial * 0.7, 0.7])
    n[0] = _unit_rows(n0 - (n0 @ u[0]) * u[0])
    return u, n


def forward(shape: HandShape, flex: np.ndarray, rotation: np.ndarray | None = None,
            position: np.ndarray | None = None) -> np.ndarray:
    """Joint positions of a hand in the Leap layout.

    ``point_{k+1} = point_k + len_k · (cos ψ_k u + sin ψ_k n)`` with ``ψ_k`` the cumulative
    flexion of the chain; fingers' metacarpals are fixed (``ψ = 0``), the thumb's is absent.

    Args:
        shape: the hand.
        flex: ``(..., 5, 3)`` flexions (rad) of the three joints of each chain.
        rotation: ``(..., 3, 3)`` palm orientation ``R_LH`` (None = identity).
        position: ``(..., 3)`` wrist position in ``L`` (m) (None = origin).

    Returns:
        ``(..., 5, 5, 3)`` positions ``carp, mcp, pip, dip, btip`` per finger, in ``L`` (m).
    """
    flex = np.asarray(flex, dtype=float)
    u, n = shape.frames
    psi = np.concatenate([np.zeros(flex.shape[:-1] + (1,)), np.cumsum(flex, axis=-1)], axis=-1)
    c, s = np.cos(psi)[..., None], np.sin(psi)[..., None]  # (..., 5, 4, 1)
    dirs = c * u[:, None, :] + s * n[:, None, :]  # (..., 5, 4, 3)
    steps = shape.bones[..., None] * dirs
    pts = np.concatenate([np.broadcast_to(shape.bases[:, None, :], steps.shape[:-2] + (1, 3)),
                          steps], axis=-2)
    pts = np.cumsum(pts, axis=-2)
    if rotation is not None:
        pts = np.einsum("...ij,...fpj->...fpi", rotation, pts)
    if position is not None:
        pts = pts + np.asarray(position)[..., None, None, :]
    return pts


def rot_z(a: np.ndarray) -> np.ndarray:
    """Rotations about z, ``(..., 3, 3)``."""
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def rot_x(a: np.ndarray) -> np.ndarray:
    """Rotations about x, ``(..., 3, 3)``."""
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)


PALM_DOWN = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]]).T
"""``R_LH`` of a hand held palm down over the sensor, fingers pointing away from the user
(Leap ``L``: x right, y up, z toward the user): ``x_H = −z_L``, ``z_H = −y_L``."""


def random_palm(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` palm orientations near palm-down (±20°) and wrist positions in the sensor box."""
    tilt = rot_z(rng.uniform(-0.35, 0.35, n)) @ rot_x(rng.uniform(-0.35, 0.35, n))
    rot = PALM_DOWN @ tilt
    pos = np.column_stack([rng.uniform(-0.1, 0.1, n), rng.uniform(0.12, 0.35, n),
                           rng.uniform(-0.08, 0.08, n)])
    return rot, pos


def pose_flex(style: HandStyle, label: int, n: int, rng: np.random.Generator,
              frames_per_rep: int = 100) -> np.ndarray:
    """``n`` frames of the flexions ``(n, 5, 3)`` (rad) a person holds for pose ``label``.

    The pose is formed ``ceil(n / frames_per_rep)`` times, each time with its own offset.
    """
    reps = -(-n // frames_per_rep)
    rep = rng.normal(0.0, style.rep_sd, (reps, 5, 3))
    base = NOMINAL[label] + style.offsets[label] + np.repeat(rep, frames_per_rep, axis=0)[:n]
    return _jitter(style, base, rng, (n, 5, 3))


def formed_pose(style: HandStyle, label: int, rng: np.random.Generator) -> np.ndarray:
    """The flexions ``(5, 3)`` of one forming of pose ``label`` (before frame jitter)."""
    return NOMINAL[label] + style.offsets[label] + rng.normal(0.0, style.rep_sd, (5, 3))


def _jitter(style: HandStyle, flex: np.ndarray, rng: np.random.Generator,
            shape: tuple[int, ...]) -> np.ndarray:
    # per-frame jitter: frame_sd on every joint, plus curl_sd scaled by how curled it is
    curl = np.clip(flex / _CURLED, 0.0, 1.0)
    out = flex + rng.normal(0.0, style.frame_sd, shape) \
        + curl * rng.normal(0.0, style.curl_sd, shape)
    return np.maximum(out, -10.0 * D2R)


def observe(style: HandStyle, flex: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Tracked joints ``(n, 5, 5, 3)`` of the flexions at random palm poses, with noise."""
    n = flex.shape[0]
    rot, pos = random_palm(rng, n)
    pts = forward(style.shape, flex, rot, pos)
    return pts + rng.normal(0.0, style.noise_m, pts.shape)


def gesture_features(style: HandStyle, label: int, n: int,
                     rng: np.random.Generator) -> np.ndarray:
    """``(n, 5)`` bending angles (rad) of ``n`` tracked frames of pose ``label``."""
    return bending_angles(observe(style, pose_flex(style, label, n, rng), rng))


TRAIN_SIZES = (0.165, 0.180, 0.195, 0.210)
"""Hand lengths (m) of the four training persons (the paper used four hand sizes)."""
UNSEEN_SIZE = 0.225
"""A hand length never seen in training (m)."""


def make_dataset(n_per_gesture: int = 8000, sizes: tuple[float, ...] = TRAIN_SIZES,
                 seed: int = 0, labels: tuple[int, ...] = tuple(GESTURES)
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gesture samples from persons of the given hand sizes, shuffled.

    Args:
        n_per_gesture: samples per gesture, split evenly over the persons.
        sizes: one person per hand length (m).
        seed: seeds the persons and the frames.
        labels: gestures to draw.

    Returns:
        ``X (n, 5)`` bending angles (rad), ``y (n,)`` labels, ``who (n,)`` person index.
    """
    rng = np.random.default_rng(seed)
    people = [person(s, rng) for s in sizes]
    xs, ys, ws = [], [], []
    per = [n_per_gesture // len(sizes) + (i < n_per_gesture % len(sizes))
           for i in range(len(sizes))]
    for label in labels:
        for i, p in enumerate(people):
            xs.append(gesture_features(p, label, per[i], rng))
            ys.append(np.full(per[i], label))
            ws.append(np.full(per[i], i))
    X, y, who = np.concatenate(xs), np.concatenate(ys), np.concatenate(ws)
    order = rng.permutation(len(y))
    return X[order], y[order], who[order]


def split(X: np.ndarray, y: np.ndarray, n_train: int = 5000
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per gesture, the first ``n_train`` samples for training and the rest held out."""
    tr = np.zeros(len(y), dtype=bool)
    for label in np.unique(y):
        idx = np.flatnonzero(y == label)
        tr[idx[:n_train]] = True
    return X[tr], y[tr], X[~tr], y[~tr]


def min_jerk(p: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress ``10p³ − 15p⁴ + 6p⁵`` of ``p`` clipped to [0, 1]."""
    p = np.clip(p, 0.0, 1.0)
    return p * p * p * (10.0 - 15.0 * p + 6.0 * p * p)


def transition_flex(start: np.ndarray, end: np.ndarray, t: np.ndarray, onsets: np.ndarray,
                    durations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flexions while moving from ``start`` to ``end`` ``(5, 3)`` with staggered fingers.

    Args:
        start, end: ``(..., 5, 3)`` flexions (rad).
        t: ``(...)`` time since the transition began (s).
        onsets, durations: ``(..., 5)`` per-finger start delay and duration (s).

    Returns:
        flexions ``(..., 5, 3)`` and per-finger linear progress ``(..., 5)`` in [0, 1].
    """
    p = np.clip((np.asarray(t)[..., None] - onsets) / durations, 0.0, 1.0)
    w = min_jerk(p)[..., None]
    return start + (end - start) * w, p


def transition_features(style: HandStyle, n: int, rng: np.random.Generator,
                        labels: tuple[int, ...] = tuple(GESTURES)) -> np.ndarray:
    """``(n, 5)`` bending angles of transition poses between random pairs of poses.

    A pose counts when at least one finger that changes state is mid-way: in the middle
    third of its travel (minimum-jerk displacement 1/3–2/3), neither straight nor curled.
    Pairs are drawn among ``labels`` (the ten gestures by default; 0 adds the rest pose).
    """
    out = np.empty((0, 5))
    labels_arr = np.asarray(labels)
    while len(out) < n:
        m = 2 * (n - len(out)) + 16
        a = rng.choice(labels_arr, m)
        b = rng.choice(labels_arr, m)
        keep = a != b
        a, b = a[keep], b[keep]
        m = len(a)
        start = NOMINAL[a] + style.offsets[a]
        end = NOMINAL[b] + style.offsets[b]
        onsets = rng.uniform(0.0, 0.1, (m, 5))
        durations = rng.uniform(0.15, 0.3, (m, 5))
        t = rng.uniform(0.0, 1.0, m) * (onsets + durations).max(axis=1)
        flex, p = transition_flex(start, end, t, onsets, durations)
        w = min_jerk(p)
        changing = np.abs(end - start).max(axis=-1) > 30.0 * D2R
        mid = (changing & (w >= 1.0 / 3.0) & (w <= 2.0 / 3.0)).any(axis=1)
        flex = _jitter(style, flex[mid], rng, flex[mid].shape)
        if len(flex):
            out = np.concatenate([out, bending_angles(observe(style, flex, rng))])
    return out[:n]
