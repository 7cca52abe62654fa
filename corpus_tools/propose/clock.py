"""Where a take lies on the timecode timeline: its DV frames, its mocap trial, its tape.

The proposer works on the take's **video clock**: seconds since the take's first DV
frame, DV frame ``k`` at ``k * 1001 / 30000`` s. The take probe
(:func:`corpus_tools.session.probe.probe_take`) gives the DV's contiguous timecode
``runs`` and the C3D trial's place on the timeline; :class:`TakeClock` turns those into
the conversions the proposer needs (DV frame index <-> timeline frame, mocap frame ->
video time) and the span a cut may cover: DV frames whose timecodes are in one run and
whose every mocap subframe lies inside the trial.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from corpus_tools.errors import CorpusError

FRAME_S = 1001 / 30000
"""Seconds per video frame."""


@dataclass(frozen=True)
class TakeClock:
    """A take's DV frames and mocap trial on the timeline (from its probe).

    Attributes
    ----------
    n_dv_frames
        Frames in the DV file.
    runs
        ``(dv_first_frame, tc_first_frame, n_frames)`` per contiguous timecode run.
    c3d_start_tc_frame, c3d_start_subframe, subframes_per_frame, n_mocap_frames
        The trial's first mocap frame on the timeline, and its length.
    mocap_first_tc, mocap_end_tc
        Timeline frames ``[first, end)`` whose mocap subframes all lie in the trial.
    """

    n_dv_frames: int
    runs: tuple[tuple[int, int, int], ...]
    c3d_start_tc_frame: int
    c3d_start_subframe: int
    subframes_per_frame: int
    n_mocap_frames: int
    mocap_first_tc: int
    mocap_end_tc: int

    @classmethod
    def from_probe(cls, probe: Mapping[str, Any], path: Any = None) -> TakeClock:
        """Read the clock from a take probe document."""
        try:
            dv, c3d = probe["dv"], probe["c3d"]
            runs = tuple(
                (int(r["dv_first_frame"]), int(r["tc_first_frame"]), int(r["n_frames"]))
                for r in dv["runs"]
            )
            return cls(
                n_dv_frames=int(dv["n_frames"]),
                runs=runs,
                c3d_start_tc_frame=int(c3d["start_tc_frame"]),
                c3d_start_subframe=int(c3d["start_subframe"]),
                subframes_per_frame=int(c3d["subframes_per_frame"]),
                n_mocap_frames=int(c3d["n_frames"]),
                mocap_first_tc=int(c3d["first_full_tc_frame"]),
                mocap_end_tc=int(c3d["end_tc_frame"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CorpusError(f"not a take probe (missing {exc})", path=path) from None

    @property
    def duration_s(self) -> float:
        """Length of the DV take (s)."""
        return self.n_dv_frames * FRAME_S

    def tc_of_dv(self, k: int) -> int:
        """Timeline frame of DV frame ``k``."""
        for first, tc, n in self.runs:
            if first <= k < first + n:
                return tc + k - first
        raise ValueError(f"DV frame {k} is not in the take")

    def cut_span(self, k: int) -> tuple[int, int]:
        """DV frames ``[lo, hi)`` that a cut holding DV frame ``k`` may cover.

        The run of timecodes that holds ``k``, narrowed to the frames fully covered by
        the mocap trial. Empty (``lo >= hi``) when ``k`` has no mocap.
        """
        for first, tc, n in self.runs:
            if first <= k < first + n:
                lo = first + max(0, self.mocap_first_tc - tc)
                hi = first + min(n, self.mocap_end_tc - tc)
                return lo, hi
        return 0, 0

    def mocap_times(self, n: int | None = None) -> np.ndarray:
        """Video time (s) of mocap frames ``0 .. n - 1`` of the trial.

        Through the timeline: mocap frame ``i`` lies in timeline frame
        ``c3d_start_tc_frame + (i + start_subframe) / subframes_per_frame``; the DV's
        first run maps timeline frames to the video clock.
        """
        n = self.n_mocap_frames if n is None else n
        first, tc, _ = self.runs[0]
        spf = self.subframes_per_frame
        sub = np.arange(n, dtype=np.float64) + self.c3d_start_subframe
        return ((self.c3d_start_tc_frame - tc + first) + sub / spf) * FRAME_S
