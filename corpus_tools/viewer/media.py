"""The MP4 a viewer page plays for an utterance.

The release's proxy (``video_mp4/<item>.mp4``: H.264 + the corpus audio) when there is
one; otherwise :func:`encode_preview` makes an equivalent file from the DV clip and the
WAV with the ffmpeg binary shipped by imageio-ffmpeg (libx264, yuv420p, AAC), so a
release without proxies can be viewed too. The DV stays the source of truth either way.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from corpus_tools.dataset import Utterance
from corpus_tools.errors import CorpusError


def encode_preview(dv: Path, wav: Path, out: Path, n_frames: int) -> None:
    """Encode ``n_frames`` DV frames and the WAV into an MP4 (browser-playable).

    H.264 ``veryfast`` CRF 23, yuv420p at the DV's 30000/1001 fps, a keyframe every 15
    frames, AAC 128 kb/s, ``+faststart``; the DV's interlaced frames are kept as they are.
    """
    import imageio_ffmpeg

    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(),
        "-hide_banner", "-nostdin", "-loglevel", "error", "-y",
        "-i", str(dv), "-i", str(wav),
        "-map", "0:v:0", "-map", "1:a:0", "-frames:v", str(n_frames),
        "-c:v", "libx264", "-preset", "veryfast", "-crf", "23", "-pix_fmt", "yuv420p",
        "-g", "15", "-c:a", "aac", "-b:a", "128k", "-movflags", "+faststart",
        str(out),
    ]  # fmt: skip
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise CorpusError(
            f"ffmpeg could not encode a preview: {result.stderr[-300:]}", path=dv
        )


def mp4_sources(utt: Utterance) -> tuple[list[Path], str]:
    """The release files the utterance's MP4 is made from, and where it comes from:
    ``([proxy], "proxy")`` or ``([dv, wav], "encoded from DV")``."""
    if utt.mp4_path is not None:
        return [utt.mp4_path], "proxy"
    return [utt.path("video"), utt.path("audio")], "encoded from DV"


def write_mp4(utt: Utterance, out: Path) -> str:
    """Write the utterance's MP4 to ``out``: a copy of the release's proxy, or one
    encoded from the DV clip by :func:`encode_preview`. Returns where it came from
    (:func:`mp4_sources`)."""
    files, source = mp4_sources(utt)
    if source == "proxy":
        shutil.copyfile(files[0], out)
    else:
        encode_preview(files[0], files[1], out, int(utt.n_video_frames))
    return source


def mp4_bytes(utt: Utterance) -> tuple[bytes, str]:
    """The utterance's MP4 and where it came from (``proxy`` or ``encoded from DV``)."""
    if utt.mp4_path is not None:
        return utt.mp4_path.read_bytes(), "proxy"
    with tempfile.TemporaryDirectory(prefix="corpus-view-") as tmp:
        out = Path(tmp) / "preview.mp4"
        source = write_mp4(utt, out)
        return out.read_bytes(), source
