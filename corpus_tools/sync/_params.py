"""Parameters, result and refusal of the sync (read :class:`SyncParams` first).

The clock model shared by every part: ``t_dat = offset + (1 + drift) * t_video``
(:class:`_Model`, measured camera lags) and the reported :class:`SyncResult` (picture
instants). A fit the data cannot support raises :class:`SyncRefusedError`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from corpus_tools.errors import CorpusError

BLOCK_FRAMES = 1 << 18
_COARSE_TOL_S = 5e-3  # assumed accuracy of a checked coarse segment lag (s)
_ROOM_COARSE_TOL_S = 0.5e-3  # the same for a first arrival (reverberant check)
_SUBWINDOWS = 4  # sub-windows per window in the drift-scanned candidate check
_PASS1_WINDOWS = 64  # windows (spread along the take) measured by the wide first pass


@dataclass(frozen=True)
class SyncParams:
    """Parameters of :func:`estimate_sync` (units in the names).

    Attributes
    ----------
    window_s, hop_s
        Length of the correlation windows and their initial spacing (s). The hop doubles
        (dropping every other window) whenever a take would need more than
        ``max_windows`` windows, which bounds memory for any take length.
    max_windows
        Most windows kept for one take.
    band_hz
        Band (Hz) the GCC-PHAT weighting keeps; outside it the camera mic hears little
        but noise. Edges are raised-cosine tapered.
    phat_beta
        Exponent of the PHAT whitening (1 = full PHAT; lower keeps some of the spectrum).
    coarse_rate_hz, coarse_cutoff_hz
        Rate (Hz) of the decimated envelope of the coarse pass (must divide the audio
        rate) and its low-pass cut-off (Hz).
    coarse_segment_s, coarse_segments
        Length (s) and most number of the take's segments located on the whole tape.
    coarse_candidates, verify_windows
        Envelope-correlation peaks per segment checked by waveform correlation, and the
        number of (loudest nearby) windows that check them.
    min_verify_psr
        Least peak-to-sidelobe ratio of that check (coherent over the windows, scanned
        over drift) for a candidate position on the tape to count.
    min_coarse_psr
        Least ratio of the best coarse candidate's verification score to the runner-up's
        (below it the position on the tape is ambiguous).
    max_drift_ppm
        Largest plausible clock drift (ppm); a fit beyond it is refused.
    min_window_psr
        Least ratio of a window's peak to its highest sidelobe (1 ms away or more) for the
        window to count as confident.
    outlier_k, outlier_floor_ms
        A confident window is an outlier when its residual exceeds ``outlier_k`` robust
        standard deviations and ``outlier_floor_ms``.
    min_windows
        Fewest windows the fit must use.
    min_inlier_fraction
        Fewest fraction of the confident windows that must lie on the fitted line.
    max_residual_ms
        Largest residual RMS (ms) of the used windows.
    max_outside_s
        How much of the take (s) may lie outside the tape (before its start or after its
        end) before the tape is said not to contain the take.
    acoustic_delay_s
        Camera-mic delay behind the DAT mics (s), see the module docstring for its sign.
    dat_channel
        DAT channel used (0 = overhead cardioid); ``None`` averages all channels.
    room_tail_s
        0: the camera audio is taken as dry enough that the direct sound is the highest
        correlation peak. > 0: the camera may hear a reverberant tail this long (s)
        behind the direct sound (a far on-camera mic): the direct sound is found as the
        first arrival, the latest-lag peak that stands out of the noise, and peaks of
        the tail behind it are the room's, not sidelobes (see :func:`estimate_sync`).
    room_retry_s
        When a dry sync (``room_tail_s`` 0) is refused for want of a clear match or
        of confident windows, it is tried again with ``room_tail_s = room_retry_s``
        (0: never).
    min_room_score
        Least peak-to-noise ratio (the coherent sum's peak over its median) of the
        reverberant coarse check for a position on the tape to count (a sanity bound:
        noise alone gives 4-6; the runner-up ratio and the first arrival decide). The
        reverberant check sums twice ``verify_windows`` windows.
    min_arrival_ratio
        Least ratio of the first arrival to the highest peak at later lags (before the
        direct sound: only noise) and 1-2 ms behind it, in the reverberant coarse check.
        On generated rooms a reflection taken for a hidden direct sound (DRR -26 dB)
        stood 2.2x above them, a direct sound at -14 dB 3.2x or more.
    max_jump_s
        Largest jump (s) of the lag line searched for (a DAT dropout or a pause of the
        deck): windows off the fitted line are measured again within +-``max_jump_s``
        and those on another line of the same drift make another segment (0: none).
    """

    window_s: float = 2.0
    hop_s: float = 1.0
    max_windows: int = 512
    band_hz: tuple[float, float] = (200.0, 4000.0)
    phat_beta: float = 1.0
    coarse_rate_hz: int = 1000
    coarse_cutoff_hz: float = 80.0
    coarse_segment_s: float = 20.0
    coarse_segments: int = 3
    coarse_candidates: int = 5
    verify_windows: int = 6
    min_verify_psr: float = 1.6
    min_coarse_psr: float = 1.5
    max_drift_ppm: float = 300.0
    min_window_psr: float = 2.0
    outlier_k: float = 4.0
    outlier_floor_ms: float = 0.05
    min_windows: int = 4
    min_inlier_fraction: float = 0.5
    max_residual_ms: float = 0.5
    max_outside_s: float = 0.0
    acoustic_delay_s: float = 0.0
    dat_channel: int | None = 0
    room_tail_s: float = 0.0
    room_retry_s: float = 0.08
    min_room_score: float = 3.0
    min_arrival_ratio: float = 2.5
    max_jump_s: float = 0.5

    def __post_init__(self) -> None:
        if not (self.window_s > 0 and self.hop_s > 0):
            raise ValueError("window_s and hop_s must be positive")
        if not 0 < self.band_hz[0] < self.band_hz[1]:
            raise ValueError(f"band_hz must be increasing and positive, got {self.band_hz}")
        if self.min_windows < 2 or self.max_windows < self.min_windows:
            raise ValueError("need 2 <= min_windows <= max_windows")


@dataclass(frozen=True)
class RunSync:
    """One timecode run of a take in its :class:`SyncResult` (units in the names).

    Attributes
    ----------
    dv_first_frame, n_frames
        Where the run lies in the DV file (frame index, frames).
    tc_first, tc_end
        Its timecode labels (``tc_end`` exclusive).
    t_video_s
        DV-file time of its first frame (``dv_first_frame * 1001 / 30000``).
    offset_s, offset_se_s
        DAT time of its first frame (picture instant) and its standard error.
    windows_used
        Windows of the run in the fit.
    timecode_error_ms
        DAT position of the run's start minus the one the previous run's line, carried
        across the break by the timecode, gives it (ms; 0 for the first run). Near 0
        when the timecode kept real time over the break (frames dropped in capture,
        free-run timecode); anything else when it restarted on a new origin.
    """

    dv_first_frame: int
    n_frames: int
    tc_first: str
    tc_end: str
    t_video_s: float
    offset_s: float
    offset_se_s: float
    windows_used: int
    timecode_error_ms: float


@dataclass(frozen=True)
class SyncResult:
    """Offset and drift of a DAT tape against one take's video clock.

    ``t_dat = offset_s + (1 + drift_ppm * 1e-6) * t_video`` (s), ``t_video`` from the
    take's first frame, ``t_dat`` from the tape's first sample.

    Attributes
    ----------
    take, dat
        Names of the take and the tape.
    offset_s, offset_se_s
        DAT time of the take's first DV frame (picture instant) and its standard error.
    drift_ppm, drift_se_ppm
        DAT clock rate error against the video clock and its standard error (ppm).
        Standard errors come from the used windows' scatter, allow for overlapping
        windows, and are widened for few windows (Student's t) so that +-3 of them is a
        99.7 % interval.
    residual_rms_ms
        RMS of the used windows' lags about the fitted line (ms).
    windows_used, windows_rejected
        Windows in the fit, and windows left out (not confident, outliers, off the tape).
    confidence
        Median peak-to-sidelobe ratio of the used windows.
    coarse_psr
        Peak-to-sidelobe ratio of the waveform check of the take's position on the tape
        (best coarse segment).
    coarse_lag_s
        Coarse lag ``t_dat - t_video`` (s) at the take's start, from the coarse pass.
    window_times_s, window_lags_s, window_psr, window_used
        Per window: video time of its centre (s), measured lag ``t_dat - t_video`` (s),
        peak-to-sidelobe ratio, and whether the fit used it.
    video_duration_s, dat_duration_s
        Lengths of the take's audio and of the tape (s).
    acoustic_delay_s
        The acoustic delay that was applied to ``offset_s``.
    polarity
        +1, or -1 when one recorder's polarity is inverted.
    jumps
        Where the lag line jumps (a DAT dropout, a pause of the deck), in time order:
        per jump ``t_video_s`` (video time of the jump), ``located_within_s`` (half-width
        of the interval it is known to lie in: one sample when the tape holds the gap's
        digital silence), ``size_s`` (change of the offset), ``offset_s`` and
        ``offset_se_s`` (the offset from the jump on, same drift). ``offset_s`` above is
        the first segment's. Empty (and left out of the JSON) for a continuous take.
        ``cause`` is ``"dat"`` for a jump of the tape, ``"timecode"`` for a DV
        timecode break (at the first frame of the run after it, exactly).
    runs, runs_fit
        A take with DV timecode breaks: its runs (:class:`RunSync`) and how they were
        fitted, ``"one_line"`` (the timecode kept the tape's time across the breaks)
        or ``"run_by_run"`` (one drift, an offset per run); empty (left out of the
        JSON) for a continuous take. See :func:`corpus_tools.sync.estimate_sync_runs`.
    """

    take: str
    dat: str
    offset_s: float
    drift_ppm: float
    offset_se_s: float
    drift_se_ppm: float
    residual_rms_ms: float
    windows_used: int
    windows_rejected: int
    confidence: float
    coarse_psr: float
    coarse_lag_s: float
    window_times_s: tuple[float, ...]
    window_lags_s: tuple[float, ...]
    window_psr: tuple[float, ...]
    window_used: tuple[bool, ...]
    video_duration_s: float
    dat_duration_s: float
    acoustic_delay_s: float = 0.0
    polarity: int = 1
    jumps: tuple[dict[str, Any], ...] = ()
    runs: tuple[RunSync, ...] = ()
    runs_fit: str = ""

    def offset_at_s(self, t_video_s: float) -> float:
        """The offset (s) of the segment that holds video time ``t_video_s``."""
        offset = self.offset_s
        for j in self.jumps:
            if t_video_s >= j["t_video_s"]:
                offset = j["offset_s"]
        return offset

    def dat_time_s(self, t_video_s: float) -> float:
        """DAT time (s) of video time ``t_video_s`` (s from the take's first frame)."""
        return self.offset_at_s(t_video_s) + (1.0 + self.drift_ppm * 1e-6) * t_video_s

    @classmethod
    def from_json_dict(cls, doc: dict[str, Any]) -> SyncResult:
        """The result that :meth:`to_json_dict` wrote (None back to NaN, lists to
        tuples); unknown keys are ignored, missing ones take their defaults."""
        names = {f.name for f in fields(cls)}
        kw: dict[str, Any] = {}
        for k, v in doc.items():
            if k not in names:
                continue
            if k == "runs":
                v = tuple(RunSync(**r) for r in v)
            elif isinstance(v, list):
                v = tuple(math.nan if x is None else x for x in v)
            elif v is None:
                v = math.nan
            kw[k] = v
        return cls(**kw)

    def to_json_dict(self) -> dict[str, object]:
        """A JSON-ready dict: tuples as lists, non-finite floats (unmeasured) as None."""

        def clean(v: object) -> object:
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v

        d = asdict(self)
        for key in ("jumps", "runs", "runs_fit"):
            if not d[key]:
                del d[key]  # a continuous take: the historical layout
        for k, v in d.items():
            d[k] = [clean(x) for x in v] if isinstance(v, tuple) else clean(v)
        return d


class SyncRefusedError(CorpusError):
    """The data cannot support a fit: the message says why and names take and tape."""

    retry: bool = True  # whether a reverberant retry might succeed


@dataclass(frozen=True)
class _Model:
    offset: float  # measured lag t_dat - t_video at t_video = 0 (s)
    drift: float  # dimensionless

    def dat_time(self, t: float | np.ndarray) -> float | np.ndarray:
        return self.offset + (1.0 + self.drift) * t


def _refuse(msg: str, take: str, dat_name: str, *, retry: bool = True) -> SyncRefusedError:
    """The refusal; ``retry`` False when a reverberant retry cannot change the cause."""
    err = SyncRefusedError(msg, item=f"take {take!r} against DAT tape {dat_name!r}")
    err.retry = retry
    return err
