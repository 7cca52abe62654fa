"""The array bundles an :class:`~corpus_tools.dataset.Utterance` returns.

Each bundle carries its own times (``time_s``: seconds from the clip start; video frame
0, mocap frame 0 and audio sample 0 are the same instant) next to the values, so that
audio, video and motion line up without the user re-deriving any rate. Shapes and units
follow the data card (``docs/DATA.md``, "Time" and "Tables").
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np


@dataclass(frozen=True, eq=False)
class Audio:
    """DAT audio on the video clock.

    Attributes
    ----------
    samples
        ``(n_samples, n_channels)``, as stored in the WAV (int16 by default, or float in
        [-1, 1) when asked for).
    rate_hz
        48000.
    """

    samples: np.ndarray
    rate_hz: int

    @property
    def time_s(self) -> np.ndarray:
        """Sample ``i`` at ``i / rate_hz`` s."""
        return np.arange(self.samples.shape[0]) / self.rate_hz


@dataclass(frozen=True, eq=False)
class Markers:
    """Normalized markers: mm in the head frame (region ``neck``: the neck frame).

    Attributes
    ----------
    names, regions
        Per marker, layout order (``regions[j]`` is the region of ``names[j]``).
    frame
        ``(n_frames,)`` mocap frame in the clip (0, 1, …).
    time_s
        ``(n_frames,)`` s, ``frame * 1001 / 120000``.
    points_mm
        ``(n_frames, n_markers, 3)`` float32 mm; NaN where not ``valid``.
    valid, filled
        ``(n_frames, n_markers)`` bool: observed or filled with a valid head fit; filled
        across a short gap.
    """

    names: tuple[str, ...]
    regions: tuple[str, ...]
    frame: np.ndarray
    time_s: np.ndarray
    points_mm: np.ndarray
    valid: np.ndarray
    filled: np.ndarray

    def marker(self, name: str) -> np.ndarray:
        """``(n_frames, 3)`` trajectory of one marker."""
        return self.points_mm[:, self.names.index(name)]


@dataclass(frozen=True, eq=False)
class Pose:
    """A rigid pose per mocap frame: ``lab = R(quaternion) @ local + translation_mm``.

    ``quaternion`` is ``(n_frames, 4)`` as ``(qw, qx, qy, qz)``, ``qw >= 0``;
    ``translation_mm`` ``(n_frames, 3)``; ``rms_mm`` the references' RMS residual;
    ``n_refs`` references used; ``valid`` whether the fit is valid (else NaN).
    """

    quaternion: np.ndarray
    translation_mm: np.ndarray
    rms_mm: np.ndarray
    n_refs: np.ndarray
    valid: np.ndarray

    def rotation_matrices(self) -> np.ndarray:
        """``(n_frames, 3, 3)`` rotation matrices of the quaternions (NaN stays NaN)."""
        w, x, y, z = (self.quaternion[:, i] for i in range(4))
        return np.stack(
            [
                np.stack(
                    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1
                ),
                np.stack(
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1
                ),
                np.stack(
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1
                ),
            ],
            axis=1,
        )


@dataclass(frozen=True, eq=False)
class HeadPose:
    """Head pose (``head``) and neck pose (``neck``; invalid in the forehead pattern)."""

    frame: np.ndarray
    time_s: np.ndarray
    head: Pose
    neck: Pose


@dataclass(frozen=True, eq=False)
class FaceMotion:
    """Per-vertex motion of the face mesh.

    Attributes
    ----------
    frame, time_s
        ``(n_frames,)`` mocap frames and their times.
    displacement_mm
        ``(n_frames, n_vertices, 3)`` float32 mm, head frame, from the mesh's rest; NaN
        where no motion is known. Vertex ``v`` is OBJ vertex ``v + 1``.
    glb_path
        The same motion as a playable glTF clip (PCA morph targets).
    """

    frame: np.ndarray
    time_s: np.ndarray
    displacement_mm: np.ndarray
    glb_path: Path


@dataclass(frozen=True, eq=False)
class Video:
    """A clip's picture: ``n_frames`` frames at 30000/1001 fps, decoded on demand.

    ``source`` is the MP4 proxy when the release has one, else the DV clip. Iterate
    :meth:`frames` for ``(height, width, 3)`` uint8 RGB arrays, one per video frame.
    """

    n_frames: int
    source: Path
    rate_hz: Fraction = Fraction(30000, 1001)

    @property
    def time_s(self) -> np.ndarray:
        """Frame ``n`` at ``n * 1001 / 30000`` s."""
        return np.arange(self.n_frames) * float(1 / self.rate_hz)

    def frames(self) -> Iterator[np.ndarray]:
        """Decoded RGB frames, first to last (:func:`.video.iter_rgb`)."""
        from corpus_tools.dataset.video import iter_rgb

        return iter_rgb(self.source, self.n_frames)
