"""WAV files (DAT captures and audio clips): probe, stream in blocks, read a range.

A DAT capture of a 70-minute tape is about 800 MB of 16-bit stereo; the sync stage reads it
once in blocks (for a decimated coarse pass) and then only the windows it needs, so nothing
here ever loads a whole file unless asked to. :func:`probe_wav` refuses the files a studio
actually produces by mistake (a 44.1 kHz export, a 24-bit capture, a mono bounce, an MP3
renamed ``.wav``) with a message naming the file, before any stage trusts them.

Raw ``int16`` reads of a plain 16-bit PCM RIFF file go straight to the bytes (``pread``,
no libsndfile handle per call): a sync job makes about a thousand small reads and
streams the whole tape once. Other files go through libsndfile.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import soundfile as sf

from corpus_tools.errors import CorpusError

__all__ = ["WavInfo", "iter_blocks", "probe_wav", "read_range"]

#: soundfile container formats accepted as "a WAV file" (RF64 is WAV beyond 4 GB).
_WAV_FORMATS = ("WAV", "WAVEX", "RF64")


@dataclass(frozen=True)
class WavInfo:
    """What :func:`probe_wav` learns from a WAV header.

    Attributes
    ----------
    rate_hz
        Sample rate (Hz).
    channels
        Number of channels.
    subtype
        soundfile subtype, e.g. ``"PCM_16"``.
    n_samples
        Frames (samples per channel).
    duration_s
        ``n_samples / rate_hz`` (s).
    """

    rate_hz: int
    channels: int
    subtype: str
    n_samples: int
    duration_s: float


def _info(path: str | os.PathLike[str]) -> Any:  # soundfile's (private) info type
    try:
        return sf.info(os.fspath(path))
    except (sf.LibsndfileError, RuntimeError, OSError) as exc:
        raise CorpusError(f"not a readable WAV file ({exc})", path=path) from None


def _declared_frames(path: str | os.PathLike[str], block_align: int) -> int | None:
    """Frames announced by a RIFF/WAVE ``data`` chunk header, or None if unknown.

    libsndfile quietly reports the frames actually present, so a capture cut short (a
    full disk, an interrupted copy) would pass unnoticed; the header still says how long
    it was meant to be. Placeholder sizes (0, 0xFFFFFFFF as RF64 and unfinished captures
    write) and non-RIFF files give None.
    """
    with open(path, "rb") as f:
        head = f.read(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            return None
        while True:
            chunk = f.read(8)
            if len(chunk) < 8:
                return None
            cid, size = chunk[:4], int.from_bytes(chunk[4:], "little")
            if cid == b"data":
                if size in (0, 0xFFFFFFFF) or block_align <= 0:
                    return None
                return size // block_align
            f.seek(size + (size & 1), os.SEEK_CUR)


@functools.lru_cache(maxsize=32)
def _pcm16_cached(path: str, _identity: tuple[int, ...]) -> tuple[int, int, int] | None:
    with open(path, "rb") as f:
        head = f.read(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            return None
        channels = 0
        while True:
            chunk = f.read(8)
            if len(chunk) < 8:
                return None
            cid, size = chunk[:4], int.from_bytes(chunk[4:], "little")
            if cid == b"fmt ":
                fmt = f.read(size)
                if len(fmt) < 16:
                    return None
                tag = int.from_bytes(fmt[0:2], "little")
                if tag == 0xFFFE and len(fmt) >= 26:  # WAVE_FORMAT_EXTENSIBLE
                    tag = int.from_bytes(fmt[24:26], "little")
                channels = int.from_bytes(fmt[2:4], "little")
                bits = int.from_bytes(fmt[14:16], "little")
                align = int.from_bytes(fmt[12:14], "little")
                if tag != 1 or bits != 16 or channels < 1 or align != 2 * channels:
                    return None
                if size & 1:
                    f.seek(1, os.SEEK_CUR)
            elif cid == b"data":
                if not channels or size in (0, 0xFFFFFFFF):
                    return None
                offset = f.tell()
                frames = min(size, os.fstat(f.fileno()).st_size - offset) // (2 * channels)
                return offset, frames, channels
            else:
                f.seek(size + (size & 1), os.SEEK_CUR)


def _pcm16_layout(path: str | os.PathLike[str]) -> tuple[int, int, int] | None:
    """(data offset in bytes, frames present, channels) of a plain 16-bit PCM RIFF file.

    None for anything else (RF64, other sample formats, odd headers): those are read by
    libsndfile. Cached per file identity (inode, size, mtime).
    """
    try:
        st = os.stat(path)
    except OSError:
        return None
    return _pcm16_cached(
        os.path.realpath(path), (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    )


def _pread_frames(
    path: str | os.PathLike[str], layout: tuple[int, int, int], fd: int, start: int, k: int
) -> np.ndarray:
    offset, _, channels = layout
    out = np.empty((k, channels), dtype="<i2")
    got = os.preadv(fd, [out.data], offset + start * 2 * channels)
    if got != out.nbytes:
        raise CorpusError(
            f"file ends at sample {start + got // (2 * channels)} while reading "
            f"[{start}, {start + k}) (truncated?)",
            path=path,
        )
    return out


def probe_wav(
    path: str | os.PathLike[str],
    *,
    rate_hz: int | None = 48000,
    channels: int | None = 2,
    subtype: str | None = "PCM_16",
) -> WavInfo:
    """Read a WAV header and check it is what the pipeline expects.

    Parameters
    ----------
    path
        The file.
    rate_hz, channels, subtype
        Expected sample rate (Hz), channel count and soundfile subtype; ``None`` skips
        that check. The defaults are a DAT capture: 48 kHz, 2 channels, 16-bit PCM.

    Raises
    ------
    CorpusError
        The file is missing, not a WAV (whatever its extension), empty, shorter than its
        header announces, or its rate, channels or sample format differ from the expected
        ones.
    """
    info = _info(path)
    if info.format not in _WAV_FORMATS:
        raise CorpusError(
            f"not a WAV file: its content is {info.format_info} ({info.format})", path=path
        )
    if rate_hz is not None and info.samplerate != rate_hz:
        raise CorpusError(
            f"sample rate is {info.samplerate} Hz, expected {rate_hz} Hz", path=path
        )
    if subtype is not None and info.subtype != subtype:
        raise CorpusError(
            f"sample format is {info.subtype_info} ({info.subtype}), expected {subtype}",
            path=path,
        )
    if channels is not None and info.channels != channels:
        raise CorpusError(f"has {info.channels} channel(s), expected {channels}", path=path)
    if info.frames <= 0:
        raise CorpusError("contains no audio samples", path=path)
    bytes_per_sample = {"PCM_16": 2, "PCM_24": 3, "PCM_32": 4, "FLOAT": 4, "DOUBLE": 8}
    if info.subtype in bytes_per_sample:
        declared = _declared_frames(path, bytes_per_sample[info.subtype] * info.channels)
        if declared is not None and declared > info.frames:
            raise CorpusError(
                f"truncated: the header announces {declared} samples, the file holds "
                f"{info.frames}",
                path=path,
            )
    return WavInfo(
        rate_hz=int(info.samplerate),
        channels=int(info.channels),
        subtype=str(info.subtype),
        n_samples=int(info.frames),
        duration_s=info.frames / info.samplerate,
    )


def _check_span(path: str | os.PathLike[str], n: int, start: int, stop: int) -> None:
    if not (0 <= start <= stop <= n):
        raise CorpusError(
            f"sample range [{start}, {stop}) is outside the file's {n} samples", path=path
        )


def iter_blocks(
    path: str | os.PathLike[str],
    block_frames: int,
    start: int = 0,
    stop: int | None = None,
    *,
    dtype: str = "float32",
) -> Iterator[np.ndarray]:
    """Stream frames ``[start, stop)`` as ``(k, channels)`` blocks of ``block_frames``.

    Values are scaled to [-1, 1) for float dtypes (soundfile's convention) and raw for
    ``"int16"``. The last block may be shorter. Memory: one block.

    Raises
    ------
    CorpusError
        Unreadable file or a range outside it.
    """
    if block_frames <= 0:
        raise ValueError(f"block_frames must be positive, got {block_frames}")
    layout = _pcm16_layout(path) if dtype == "int16" else None
    if layout is not None:
        stop = layout[1] if stop is None else stop
        _check_span(path, layout[1], start, stop)
        fd = os.open(path, os.O_RDONLY)
        try:
            for pos in range(start, stop, block_frames):
                yield _pread_frames(path, layout, fd, pos, min(block_frames, stop - pos))
        finally:
            os.close(fd)
        return
    info = _info(path)
    stop = info.frames if stop is None else stop
    _check_span(path, info.frames, start, stop)
    try:
        with sf.SoundFile(os.fspath(path)) as f:
            f.seek(start)
            pos = start
            while pos < stop:
                k = min(block_frames, stop - pos)
                block = f.read(k, dtype=dtype, always_2d=True)
                if block.shape[0] != k:
                    raise CorpusError(
                        f"file ends at sample {pos + block.shape[0]}, its header "
                        f"announces {info.frames} (truncated?)",
                        path=path,
                    )
                pos += k
                yield block
    except sf.LibsndfileError as exc:
        raise CorpusError(f"cannot read audio ({exc})", path=path) from None


def read_range(
    path: str | os.PathLike[str], start: int, stop: int, *, dtype: str = "float32"
) -> np.ndarray:
    """Frames ``[start, stop)`` as one ``(stop - start, channels)`` array.

    Raises
    ------
    CorpusError
        Unreadable file or a range outside it.
    """
    layout = _pcm16_layout(path) if dtype == "int16" else None
    if layout is not None:
        _check_span(path, layout[1], start, stop)
        fd = os.open(path, os.O_RDONLY)
        try:
            return _pread_frames(path, layout, fd, start, stop - start)
        finally:
            os.close(fd)
    info = _info(path)
    _check_span(path, info.frames, start, stop)
    try:
        with sf.SoundFile(os.fspath(path)) as f:
            f.seek(start)
            out = f.read(stop - start, dtype=dtype, always_2d=True)
    except sf.LibsndfileError as exc:
        raise CorpusError(f"cannot read audio ({exc})", path=path) from None
    if out.shape[0] != stop - start:
        raise CorpusError(
            f"file ends at sample {start + out.shape[0]}, its header announces "
            f"{info.frames} (truncated?)",
            path=path,
        )
    return out
