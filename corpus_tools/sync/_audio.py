"""Audio sources for the sync: a DAT tape as a WAV file or an array, read in blocks.

Read :class:`AudioSource` first; :func:`_mono` turns a block into the one channel the
correlations use.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from corpus_tools.io import wav


class AudioSource(Protocol):
    """Random-access audio: a DAT tape as a file or an array."""

    @property
    def n_frames(self) -> int:
        """Frames (samples per channel)."""
        ...

    def iter_blocks(self, block_frames: int) -> Iterator[np.ndarray]:
        """All frames as ``(k, channels)`` blocks in order: float, or int16 (2**15 = 1)."""
        ...

    def read(self, start: int, stop: int) -> np.ndarray:
        """Frames ``[start, stop)`` (inside the source): ``(k, channels)``, as above."""
        ...


@dataclass(frozen=True)
class ArrayAudio:
    """An in-memory (or memory-mapped) ``(n,)`` or ``(n, channels)`` signal."""

    data: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.data.shape[0])

    def iter_blocks(self, block_frames: int) -> Iterator[np.ndarray]:
        for a in range(0, self.n_frames, block_frames):
            yield _as_float(self.data[a : a + block_frames])

    def read(self, start: int, stop: int) -> np.ndarray:
        return _as_float(self.data[start:stop])


@dataclass(frozen=True)
class WavAudio:
    """A WAV file, read in blocks or ranges through :mod:`corpus_tools.io.wav`."""

    path: Path
    frames: int

    @classmethod
    def open(cls, path: str | os.PathLike[str], **expect: object) -> WavAudio:
        """Probe ``path`` (a DAT capture by default, see :func:`~wav.probe_wav`)."""
        info = wav.probe_wav(path, **expect)  # type: ignore[arg-type]
        return cls(Path(path), info.n_samples)

    @property
    def n_frames(self) -> int:
        return self.frames

    def iter_blocks(self, block_frames: int) -> Iterator[np.ndarray]:
        # int16 as stored: only the channel used is converted to float
        yield from wav.iter_blocks(self.path, block_frames, dtype="int16")

    def read(self, start: int, stop: int) -> np.ndarray:
        return wav.read_range(self.path, start, stop, dtype="int16")


def _as_float(x: np.ndarray) -> np.ndarray:
    """Samples as float32 in [-1, 1): int16 is scaled by 1/32768."""
    x = np.asarray(x)
    if x.dtype == np.int16:
        y = x.astype(np.float32)
        y *= np.float32(1.0 / 32768.0)  # exact: a power of two
        return y
    return x.astype(np.float32, copy=False)


def _mono(block: np.ndarray, channel: int | None) -> np.ndarray:
    """``(k,)`` float32 from a ``(k,)`` or ``(k, c)`` block: one channel or the mean.

    The mean is float32 ``(x0 + x1) / 2`` for two channels; of int16 samples it is
    formed exactly in integers first (the same float32 values as a float
    ``mean`` over the channel axis, with less work).
    """
    x = np.asarray(block)
    if x.ndim == 2 and channel is not None:
        x = x[:, min(channel, x.shape[1] - 1)]  # pick before converting
    if x.ndim == 1:
        return np.ascontiguousarray(_as_float(x))
    if x.shape[1] == 2 and x.dtype == np.int16:
        y = (x[:, 0].astype(np.int32) + x[:, 1]).astype(np.float32)
        y *= np.float32(0.5 / 32768.0)  # exact: a power of two
        return y
    x = _as_float(x)
    if x.shape[1] == 2:
        y = x[:, 0] + x[:, 1]
        y *= np.float32(0.5)
        return y
    return x.mean(axis=1, dtype=np.float32)
