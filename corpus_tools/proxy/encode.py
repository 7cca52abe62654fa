"""Encode one utterance's proxy: its DV clip and WAV as H.264 + AAC in an MP4 file.

Read :func:`encode_proxy` first: it runs the ffmpeg binary shipped in ``imageio-ffmpeg``
with the arguments of :func:`ffmpeg_args`, writes atomically, then checks the file it wrote
with :func:`check_proxy` (the MP4's own tables, no decoding). What the file is:

* **Video**: H.264 (libx264, which that ffmpeg build includes), yuv420p (4:1:1 DV chroma
  resampled by swscale in bit-exact mode; the picture is not deinterlaced), 720x480 with
  the DV's sample aspect ratio, constant 30000/1001 fps: every frame lasts 1001 ticks of a
  30000 Hz track clock, so frame ``k`` is presented at ``k * 1001 / 30000`` s, the same
  instant as DV frame ``k`` of the clip. A keyframe at least every
  :attr:`ProxySettings.keyint` frames (0.5 s by default), so a player seeks to any frame
  by decoding at most that many.
* **Audio**: the clip's WAV (48 kHz, 2 channels) in AAC-LC (ffmpeg's native encoder with
  its ``fast`` coder: about a third of the default coder's cost, for a proxy).
  AAC needs 1024 *priming* samples before the first real one; the encoder emits them and
  the muxer writes an edit list whose audio entry starts at media time 1024 and lasts
  exactly the WAV's sample count (:func:`check_proxy` verifies both), so browsers and
  ffmpeg present sample ``i`` at ``i / 48000`` s, aligned with video frame 0.
* **Deterministic bytes**: one thread everywhere, ``-bitexact`` flags (no encoder string,
  no creation time), no metadata or chapters copied, the movie timescale fixed at 240000
  (a multiple of both track clocks, so the edit lists are exact). Same ffmpeg binary and
  same inputs give the same bytes; the binary's version is in the release's tool versions.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import soundfile

from corpus_tools.atomic import atomic_path
from corpus_tools.checks import check_option
from corpus_tools.errors import CorpusError
from corpus_tools.proxy.mp4 import Movie, read_tracks

FRAME_TICKS = 1001
"""Duration of one video frame in the video track's clock (:data:`VIDEO_TIMESCALE`)."""
VIDEO_TIMESCALE = 30000
AUDIO_RATE_HZ = 48000
MOVIE_TIMESCALE = 240000
"""Movie clock: a multiple of 30000 and 48000, so both edit lists are exact integers."""
PRESETS = (
    "ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower",
    "veryslow",
)  # fmt: skip


@dataclass(frozen=True)
class ProxySettings:
    """Encoder settings of a proxy (config ``proxy:``).

    Attributes
    ----------
    preset
        libx264 speed preset (``ultrafast`` … ``veryslow``): faster presets make larger
        files for the same quality. Chosen by measurement (``benchmarks/proxy_speed.py``).
    crf
        libx264 constant rate factor (0-51, lower is better quality; 23 is x264's default).
    keyint
        Largest distance between keyframes, frames.
    audio_kbps
        AAC bit rate for the two channels, kbit/s.
    """

    preset: str = "ultrafast"
    crf: int = 23
    keyint: int = 15
    audio_kbps: int = 192

    def __post_init__(self) -> None:
        check_option("x264 preset", self.preset, PRESETS)
        if not 0 <= self.crf <= 51:
            raise CorpusError(f"crf {self.crf} is not in 0..51")
        if self.keyint < 1:
            raise CorpusError(f"keyint {self.keyint} must be at least 1 frame")
        if not 16 <= self.audio_kbps <= 512:
            raise CorpusError(f"audio_kbps {self.audio_kbps} is not in 16..512")


@dataclass(frozen=True)
class ProxyCheck:
    """What :func:`check_proxy` found in a proxy file.

    Attributes
    ----------
    n_frames
        Video frames (each :data:`FRAME_TICKS` long).
    n_audio_samples
        Audio samples per channel presented (the audio edit's duration).
    audio_priming_samples
        Encoder priming samples skipped by the edit list (1024 for ffmpeg's AAC).
    size_bytes
        File size.
    """

    n_frames: int
    n_audio_samples: int
    audio_priming_samples: int
    size_bytes: int


def ffmpeg_exe() -> str:
    """Path of the ffmpeg binary shipped in the ``imageio-ffmpeg`` wheel."""
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def ffmpeg_args(
    dv: str | os.PathLike[str],
    wav: str | os.PathLike[str],
    out: str | os.PathLike[str],
    settings: ProxySettings,
) -> list[str]:
    """The ffmpeg command line that encodes ``dv`` + ``wav`` into the MP4 ``out``."""
    bitexact = "+bitexact"
    return [
        ffmpeg_exe(), "-nostdin", "-hide_banner", "-loglevel", "error", "-y",
        "-threads", "1", "-filter_threads", "1", "-fflags", bitexact,
        "-i", os.fspath(dv), "-i", os.fspath(wav),
        "-map", "0:v:0", "-map", "1:a:0", "-map_metadata", "-1", "-map_chapters", "-1",
        # picture: bit-exact chroma resampling to 4:2:0, constant 30000/1001 fps
        "-vf", "scale=flags=bitexact,format=yuv420p",
        "-fps_mode", "cfr", "-r", "30000/1001",
        "-c:v", "libx264", "-preset", settings.preset, "-crf", str(settings.crf),
        "-g", str(settings.keyint), "-threads:v", "1", "-flags:v", bitexact,
        # sound: the WAV as AAC-LC; the muxer's edit list skips the encoder's priming
        "-c:a", "aac", "-aac_coder", "fast", "-b:a", f"{settings.audio_kbps}k",
        "-flags:a", bitexact,
        # container: exact edit lists, index first (playback starts before the end is
        # read), no encoder string or creation time
        "-movie_timescale", str(MOVIE_TIMESCALE),
        "-video_track_timescale", str(VIDEO_TIMESCALE),
        "-movflags", "+faststart", "-fflags", bitexact, "-f", "mp4", os.fspath(out),
    ]  # fmt: skip


def check_proxy(
    path: str | os.PathLike[str], *, n_frames: int, n_samples: int
) -> ProxyCheck:
    """Check a proxy against its clip from the MP4 tables alone.

    Video: ``n_frames`` samples, every one :data:`FRAME_TICKS` long at
    :data:`VIDEO_TIMESCALE`, one edit lasting them all. Audio at 48 kHz: one edit that
    starts at a positive media time (the priming samples) and lasts ``n_samples``.

    Raises
    ------
    CorpusError
        Naming the file and the first check that failed.
    """
    movie = read_tracks(path)
    video, audio = movie.track("vide"), movie.track("soun")
    problems = []
    if video.timescale != VIDEO_TIMESCALE or video.sample_deltas != (
        (n_frames, FRAME_TICKS),
    ):
        problems.append(
            f"video has {video.sample_count} frames, durations {video.sample_deltas} at "
            f"{video.timescale} Hz; expected {n_frames} x {FRAME_TICKS} at "
            f"{VIDEO_TIMESCALE} Hz"
        )
    edits = _edit_samples(movie, video.edits, VIDEO_TIMESCALE)
    if len(edits) != 1 or edits[0][0] != n_frames * FRAME_TICKS:
        problems.append(
            f"video edit list {video.edits} does not span the {n_frames} frames"
        )
    aedits = _edit_samples(movie, audio.edits, AUDIO_RATE_HZ)
    if audio.timescale != AUDIO_RATE_HZ:
        problems.append(f"audio track clock is {audio.timescale} Hz, not 48000")
    elif len(aedits) != 1 or aedits[0][0] != n_samples or aedits[0][1] <= 0:
        problems.append(
            f"audio edit list {audio.edits} does not skip the priming samples and span "
            f"{n_samples} samples"
        )
    if problems:
        raise CorpusError("proxy check failed: " + "; ".join(problems), path=path)
    return ProxyCheck(
        n_frames=n_frames,
        n_audio_samples=n_samples,
        audio_priming_samples=aedits[0][1],
        size_bytes=Path(path).stat().st_size,
    )


def _edit_samples(movie: Movie, edits, timescale: int) -> list[tuple[int, int]]:
    """Edits as (duration, media start) in the track clock; inexact durations as -1."""
    out = []
    for e in edits:
        ticks = e.duration * timescale
        dur = ticks // movie.timescale if ticks % movie.timescale == 0 else -1
        out.append((dur, e.media_time))
    return out


def encode_proxy(
    dv: str | os.PathLike[str],
    wav: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    n_frames: int,
    settings: ProxySettings | None = None,
) -> ProxyCheck:
    """Write the proxy MP4 of one clip to ``out`` (atomically) and check it.

    Parameters
    ----------
    dv, wav
        The utterance's DV clip and synced WAV (48 kHz, 2 channels).
    out
        The MP4 to write.
    n_frames
        The clip's video frames (the segment record's ``n_video_frames``).
    settings
        Encoder settings; default :class:`ProxySettings`.

    Raises
    ------
    CorpusError
        The WAV is not 48 kHz stereo, ffmpeg fails (its message is quoted), or the file
        fails :func:`check_proxy`; ``out`` is then left as it was.
    """
    settings = settings or ProxySettings()
    try:
        info = soundfile.info(os.fspath(wav))
    except (RuntimeError, soundfile.LibsndfileError) as exc:
        raise CorpusError(f"cannot read WAV: {exc}", path=wav) from exc
    if info.samplerate != AUDIO_RATE_HZ or info.channels != 2:
        raise CorpusError(
            f"WAV is {info.samplerate} Hz, {info.channels} channels; expected 48000 Hz "
            "stereo",
            path=wav,
        )
    with atomic_path(out) as tmp:
        proc = subprocess.run(
            ffmpeg_args(dv, wav, tmp, settings),
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            env={**os.environ, "TZ": "UTC"},
            check=False,
        )
        if proc.returncode != 0:
            last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
            raise CorpusError(f"ffmpeg could not encode the proxy: {last}", path=dv)
        check = check_proxy(tmp, n_frames=n_frames, n_samples=info.frames)
    return check
