"""Synthetic head, torso and facial motion for the sample session, and its marker gaps.

Frames (all positions in mm):

* **head frame** = the layout's template frame: origin at the temple midpoint, +x to the
  speaker's left, +y up, +z forward. A face or head-reference marker at rest sits at its
  layout ``x_mm, y_mm, z_mm``; articulation moves the face markers in this frame, the head
  references (forehead, temples, nose bridge) never move in it (rigid with the skull).
* **neck frame** = the torso's frame, equal to the template frame at rest; the neck
  references are rigid in it, the other neck markers stretch a little with head pitch.
* **lab frame** (Vicon): +X to the speaker's left, +Y from the speaker away from the
  camera (the speaker faces -Y, towards the camera), +Z up; the head origin rests at
  :data:`HEAD_REST_LAB_MM` = (0, 0, 1600), the head frame's axes map to lab +X, +Z, -Y.

A pose ``(R, t)`` maps a frame into the lab: ``lab = R @ p + t``. The torso pose is small
band-limited motion about a pivot low in the chest; the head pose is the torso pose
composed with a relative rotation (up to about 15 degrees) and shift (up to about 15 mm)
about a pivot near the top of the neck, so ``R_head = R_torso @ R_rel``.

Motion is a sum of a few sinusoids with random frequencies (0.04-0.5 Hz) and phases per
channel: smooth, band-limited, cheap to evaluate at any instant, and bounded by the sum of
its amplitudes (so the stated maxima hold exactly).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from corpus_tools.session.layout import Layout

#: Head frame -> lab rotation at rest (columns: head +x, +y, +z in lab coordinates).
LAB_FROM_HEAD_REST = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: Lab position (mm) of the head origin (temple midpoint) at rest.
HEAD_REST_LAB_MM = np.array([0.0, 0.0, 1600.0])
#: Pivot of the head on the neck, head frame (mm).
HEAD_PIVOT_MM = np.array([0.0, -60.0, -30.0])
#: Pivot of the torso sway, torso frame (mm).
TORSO_PIVOT_MM = np.array([0.0, -300.0, -40.0])
#: Jaw rotation axis: parallel to head +x through this point (mm), just below the temples.
JAW_AXIS_MM = np.array([0.0, -20.0, -8.0])
#: Jaw rotation at full opening (rad): about 12 mm at the chin, 9-10 mm at the lower lip.
JAW_MAX_RAD = 0.125

_HEAD_ROT_AMP_RAD = np.radians([10.0, 12.0, 5.0])  # pitch (x), yaw (y), roll (z)
_HEAD_SHIFT_AMP_MM = np.array([8.0, 5.0, 8.0])
_TORSO_ROT_AMP_RAD = np.radians([1.5, 2.0, 1.0])
_TORSO_SHIFT_AMP_MM = np.array([3.0, 2.0, 3.0])
_N_SINES = 4


@dataclass(frozen=True)
class SmoothSignal:
    """Band-limited random signal ``x_c(t) = sum_j a[c,j] sin(2 pi f[c,j] t + p[c,j])``.

    Attributes
    ----------
    freqs_hz, amps, phases_rad
        ``(n_channels, n_sines)`` arrays; ``|x_c| <= amps[c].sum()`` always.
    """

    freqs_hz: np.ndarray
    amps: np.ndarray
    phases_rad: np.ndarray

    def __call__(self, t_s: np.ndarray) -> np.ndarray:
        """Values at times ``t_s`` (``(n,)`` s): ``(n, n_channels)``."""
        t = np.asarray(t_s, dtype=np.float64)[:, None, None]
        arg = 2.0 * np.pi * self.freqs_hz[None] * t + self.phases_rad[None]
        return np.sum(self.amps[None] * np.sin(arg), axis=2)


def _smooth_signal(rng: np.random.Generator, peak: np.ndarray) -> SmoothSignal:
    n = peak.shape[0]
    freqs = rng.uniform(0.04, 0.5, (n, _N_SINES))
    weights = rng.uniform(0.3, 1.0, (n, _N_SINES))
    amps = peak[:, None] * weights / weights.sum(axis=1, keepdims=True)
    phases = rng.uniform(0.0, 2.0 * np.pi, (n, _N_SINES))
    return SmoothSignal(freqs, amps, phases)


@dataclass(frozen=True)
class Events:
    """Brief facial gestures (blinks, eyebrow raises): a ``sin^2`` bump per event.

    Attributes
    ----------
    start_s, duration_s, amplitude
        ``(n_events,)`` each: when (s, take time), how long (s), how strong (0-1).
    """

    start_s: np.ndarray
    duration_s: np.ndarray
    amplitude: np.ndarray

    def __call__(self, t_s: np.ndarray) -> np.ndarray:
        """Activation in [0, 1] at times ``t_s`` (``(n,)``), the maximum over events."""
        t = np.asarray(t_s, dtype=np.float64)
        out = np.zeros(t.shape[0])
        for s, d, a in zip(self.start_s, self.duration_s, self.amplitude, strict=True):
            lo, hi = np.searchsorted(t, [s, s + d])
            u = (t[lo:hi] - s) / d
            out[lo:hi] = np.maximum(out[lo:hi], a * np.sin(np.pi * u) ** 2)
        return out


def _events(
    rng: np.random.Generator,
    t0_s: float,
    t1_s: float,
    mean_gap_s: float,
    dur_s: tuple[float, float],
    amp: tuple[float, float],
) -> Events:
    starts, durs, amps = [], [], []
    t = t0_s + rng.uniform(0.3, mean_gap_s)
    while t < t1_s:
        starts.append(t)
        durs.append(rng.uniform(*dur_s))
        amps.append(rng.uniform(*amp))
        t += durs[-1] + rng.exponential(mean_gap_s) + 0.5
    return Events(np.array(starts), np.array(durs), np.array(amps))


@dataclass(frozen=True)
class TakeMotion:
    """Everything random about one take's motion except the speech drives.

    Attributes
    ----------
    head_rot_rad, head_shift_mm
        Head rotation vector (relative to the torso, head frame) and shift.
    torso_rot_rad, torso_shift_mm
        Torso rotation vector (about :data:`TORSO_PIVOT_MM`) and shift.
    blinks, brows
        Eye blinks (about every 4 s, 0.15-0.3 s) and eyebrow raises.
    """

    head_rot_rad: SmoothSignal
    head_shift_mm: SmoothSignal
    torso_rot_rad: SmoothSignal
    torso_shift_mm: SmoothSignal
    blinks: Events
    brows: Events


def draw_take_motion(rng: np.random.Generator, t0_s: float, t1_s: float) -> TakeMotion:
    """Draw the random motion of a take spanning take times ``[t0_s, t1_s]`` (s)."""
    return TakeMotion(
        head_rot_rad=_smooth_signal(rng, _HEAD_ROT_AMP_RAD),
        head_shift_mm=_smooth_signal(rng, _HEAD_SHIFT_AMP_MM),
        torso_rot_rad=_smooth_signal(rng, _TORSO_ROT_AMP_RAD),
        torso_shift_mm=_smooth_signal(rng, _TORSO_SHIFT_AMP_MM),
        blinks=_events(rng, t0_s, t1_s, 3.5, (0.15, 0.3), (0.85, 1.0)),
        brows=_events(rng, t0_s, t1_s, 5.0, (0.4, 1.0), (0.4, 1.0)),
    )


@dataclass(frozen=True)
class Poses:
    """Head and torso poses at ``n`` instants: ``lab = R @ p + t`` (mm).

    Attributes
    ----------
    head_r, torso_r
        ``(n, 3, 3)`` rotations (head frame -> lab, torso frame -> lab).
    head_t_mm, torso_t_mm
        ``(n, 3)`` translations (mm, lab).
    pitch_rad
        ``(n,)`` head pitch relative to the torso (rotation about head +x; positive nods
        the face down), which stretches the neck.
    """

    head_r: np.ndarray
    head_t_mm: np.ndarray
    torso_r: np.ndarray
    torso_t_mm: np.ndarray
    pitch_rad: np.ndarray


def poses(motion: TakeMotion, t_s: np.ndarray) -> Poses:
    """Head and torso poses at take times ``t_s`` (``(n,)`` s)."""
    rel_v = motion.head_rot_rad(t_s)
    r_rel = Rotation.from_rotvec(rel_v).as_matrix()
    r_t = Rotation.from_rotvec(motion.torso_rot_rad(t_s)).as_matrix()
    torso_r = LAB_FROM_HEAD_REST[None] @ r_t
    torso_t = (
        HEAD_REST_LAB_MM
        + (TORSO_PIVOT_MM - r_t @ TORSO_PIVOT_MM + motion.torso_shift_mm(t_s))
        @ LAB_FROM_HEAD_REST.T
    )
    head_r = torso_r @ r_rel
    local = HEAD_PIVOT_MM - r_rel @ HEAD_PIVOT_MM + motion.head_shift_mm(t_s)
    head_t = torso_t + np.einsum("nij,nj->ni", torso_r, local)
    return Poses(head_r, head_t, torso_r, torso_t, rel_v[:, 0].copy())


@dataclass(frozen=True)
class MarkerModel:
    """How each marker of a layout moves, as per-marker coefficients (``(m,)`` arrays).

    Built once per layout by :func:`marker_model`; :func:`face_positions` applies it.
    """

    template_mm: np.ndarray  # (m, 3)
    is_neck: np.ndarray  # bool: lives in the torso frame
    jaw_w: np.ndarray  # share of the jaw rotation
    lip_w: np.ndarray  # share of rounding / spreading (lips 1, perioral cheeks less)
    lower_lip: np.ndarray  # extra drop of the lower lip with opening (mm at full)
    upper_lip: np.ndarray  # raise of the upper lip with opening (mm at full)
    brow_w: np.ndarray  # eyebrow raise (mm at full)
    lid_w: np.ndarray  # blink: upper lid down (negative mm), lower lid up
    stretch_w: np.ndarray  # neck stretch per rad of pitch (mm, along y)


def marker_model(layout: Layout) -> MarkerModel:
    """Per-marker articulation coefficients for a layout (see the module docstring)."""
    n = len(layout.markers)
    tpl = layout.template()
    z = np.zeros(n)
    jaw_w, lip_w, lower, upper, brow, lid, stretch = (z.copy() for _ in range(7))
    is_neck = np.zeros(n, bool)
    for i, m in enumerate(layout.markers):
        x, y, _ = m.template_mm
        if m.role in ("head_ref", "neck_ref"):
            is_neck[i] = m.role == "neck_ref"
            continue
        if m.role == "neck":
            is_neck[i] = True
            stretch[i] = -20.0 * np.clip((y + 170.0) / 50.0, 0.0, 1.0)
            continue
        name = m.name
        if m.region == "jaw":
            jaw_w[i] = 1.0
        elif m.region == "contour":
            jaw_w[i] = np.clip((-y - 40.0) / 40.0, 0.0, 1.0)
        elif m.region == "cheek":
            jaw_w[i] = np.clip((-y - 40.0) / 45.0, 0.0, 1.0)
            if abs(x) < 35.0 and y <= -45.0:
                lip_w[i] = 0.3
        elif m.region == "lip":
            lip_w[i] = 1.0
            if "corner" in name:
                jaw_w[i] = 0.45
                lower[i] = 0.5
            elif "lower" in name:
                jaw_w[i] = 1.0
                lower[i] = 1.5
            else:  # upper lip, philtrum
                jaw_w[i] = 0.05
                upper[i] = 0.8 if "upper" in name else 0.3
        elif m.region == "eyebrow":
            brow[i] = 1.2 if "glabella" in name else 3.0
        elif m.region == "eye":
            if "upper" in name:
                lid[i] = -7.0
            elif "lower" in name:
                lid[i] = 1.0
    return MarkerModel(tpl, is_neck, jaw_w, lip_w, lower, upper, brow, lid, stretch)


def face_positions(
    model: MarkerModel,
    opening: np.ndarray,
    rounding: np.ndarray,
    blink: np.ndarray,
    brow: np.ndarray,
    pitch_rad: np.ndarray,
) -> np.ndarray:
    """True marker positions in their own frame (head or neck), ``(n, m, 3)`` mm.

    Parameters
    ----------
    model
        Coefficients from :func:`marker_model`.
    opening, rounding
        ``(n,)`` mouth opening in [0, 1] and lip rounding (+) / spreading (-) in [-1, 1].
    blink, brow
        ``(n,)`` blink closure and eyebrow raise in [0, 1].
    pitch_rad
        ``(n,)`` head pitch relative to the torso (stretches the neck markers).
    """
    tpl = model.template_mm
    n = opening.shape[0]
    p = np.broadcast_to(tpl, (n, *tpl.shape)).copy()
    x = tpl[:, 0]
    # Lips: rounding pulls the corners in and pushes the lips forward, spreading pulls
    # them out and slightly back.
    r_pos = np.maximum(rounding, 0.0)[:, None]
    r_neg = np.maximum(-rounding, 0.0)[:, None]
    p[:, :, 0] -= model.lip_w * x * (0.22 * r_pos - 0.14 * r_neg)
    protrude = model.lip_w * (1.0 - 0.4 * np.clip(np.abs(x) / 25.0, 0.0, 1.0))
    p[:, :, 2] += protrude * (5.0 * r_pos - 1.5 * r_neg)
    o = opening[:, None]
    p[:, :, 1] += model.upper_lip * o - model.lower_lip * o
    # Jaw: rotation about an axis parallel to +x through JAW_AXIS_MM; a positive angle
    # moves points in front of and below the axis down and back.
    ang = JAW_MAX_RAD * model.jaw_w[None] * o
    c, s = np.cos(ang), np.sin(ang)
    dy = p[:, :, 1] - JAW_AXIS_MM[1]
    dz = p[:, :, 2] - JAW_AXIS_MM[2]
    p[:, :, 1] = JAW_AXIS_MM[1] + c * dy - s * dz
    p[:, :, 2] = JAW_AXIS_MM[2] + s * dy + c * dz
    # Eyes and brows.
    p[:, :, 1] += model.lid_w * blink[:, None] + model.brow_w * brow[:, None]
    p[:, :, 2] += 0.15 * model.brow_w * brow[:, None]
    # Neck skin stretches with head pitch (chin up = negative pitch lifts it).
    p[:, :, 1] += model.stretch_w * pitch_rad[:, None]
    return p


def to_lab(model: MarkerModel, local_mm: np.ndarray, pose: Poses) -> np.ndarray:
    """Map ``(n, m, 3)`` head/neck-frame positions into the lab through the poses."""
    head = np.einsum("nij,nmj->nmi", pose.head_r, local_mm) + pose.head_t_mm[:, None]
    neck = np.einsum("nij,nmj->nmi", pose.torso_r, local_mm) + pose.torso_t_mm[:, None]
    return np.where(model.is_neck[None, :, None], neck, head)


# --------------------------------------------------------------------------------- gaps


@dataclass(frozen=True)
class Gap:
    """Frames ``[start, start + length)`` of marker ``marker`` (index in the pattern)."""

    marker: int
    start: int
    length: int


def draw_gaps(
    rng: np.random.Generator,
    n_frames: int,
    roles: tuple[str, ...],
    names: tuple[str, ...],
    *,
    rate_hz: float = 120.0,
    protect_first: int = 0,
) -> tuple[Gap, ...]:
    """Occlusions of a trial: short (2-10 frames) and long (0.2-1 s) on face markers,
    occasional short ones on one temple or forehead marker at a time.

    At least one of each kind is drawn when the pattern has such markers; no gap starts
    before frame ``protect_first`` (the reference pose frame of the first take); two head
    reference gaps never overlap (one missing reference at a time, with a frame apart).
    """
    duration_s = n_frames / rate_hz
    face = [i for i, r in enumerate(roles) if r == "face"]
    head_gap_ok = [
        i
        for i, (r, nm) in enumerate(zip(roles, names, strict=True))
        if r == "head_ref" and ("temple" in nm or "forehead" in nm)
    ]
    gaps: list[Gap] = []

    def place(candidates: list[int], n: int, lengths: tuple[int, int]) -> None:
        for _ in range(n):
            length = int(rng.integers(lengths[0], lengths[1] + 1))
            lo = protect_first
            hi = n_frames - length
            if hi <= lo:
                return
            gaps.append(
                Gap(int(rng.choice(candidates)), int(rng.integers(lo, hi + 1)), length)
            )

    if face:
        place(face, max(1, int(rng.poisson(0.6 * duration_s))), (2, 10))
        place(face, max(1, int(rng.poisson(0.2 * duration_s))), (24, 120))
    if head_gap_ok:
        busy = np.zeros(n_frames + 2, bool)
        n_ref = max(1, int(rng.poisson(0.15 * duration_s)))
        for _ in range(n_ref * 4):  # a few tries per gap to find a free stretch
            if n_ref == 0:
                break
            length = int(rng.integers(2, 11))
            hi = n_frames - length
            if hi <= protect_first:
                break
            start = int(rng.integers(protect_first, hi + 1))
            if busy[start : start + length + 2].any():
                continue
            busy[start : start + length + 2] = True
            gaps.append(Gap(int(rng.choice(head_gap_ok)), start, length))
            n_ref -= 1
    return tuple(sorted(gaps, key=lambda g: (g.start, g.marker, g.length)))


def gap_mask(gaps: tuple[Gap, ...], n_frames: int, n_markers: int) -> np.ndarray:
    """``(n_frames, n_markers)`` bool, True where a marker is occluded."""
    mask = np.zeros((n_frames, n_markers), bool)
    for g in gaps:
        mask[g.start : g.start + g.length, g.marker] = True
    return mask
