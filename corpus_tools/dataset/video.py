"""Decode a clip's picture (MP4 proxy or DV) into RGB arrays with ffmpeg.

:func:`iter_rgb` drives the ffmpeg binary shipped by imageio-ffmpeg through
``imageio_ffmpeg.read_frames`` (raw ``rgb24`` frames on a pipe), so any container
ffmpeg reads works; the frame size comes from ffmpeg's own stream report. DV frames are
interlaced and stay so (no deinterlacing, no scaling: the pixels the file holds).
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np

from corpus_tools.errors import CorpusError


def iter_rgb(
    path: str | os.PathLike[str], n_frames: int | None = None
) -> Iterator[np.ndarray]:
    """Yield the file's frames as ``(height, width, 3)`` uint8 RGB arrays.

    ``n_frames``: the count the index promises; a file that decodes to another count
    raises :class:`CorpusError` after its last frame (a truncated or foreign file).
    """
    import imageio_ffmpeg

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise CorpusError("video file not found", path=path)
    gen = imageio_ffmpeg.read_frames(path, pix_fmt="rgb24", bits_per_pixel=24)
    try:
        meta = next(gen)
        width, height = meta["size"]
        count = 0
        for raw in gen:
            count += 1
            yield np.frombuffer(raw, np.uint8).reshape(height, width, 3)
    except (OSError, RuntimeError, StopIteration) as exc:
        raise CorpusError(f"cannot decode video ({exc})", path=path) from None
    finally:
        gen.close()
    if n_frames is not None and count != n_frames:
        raise CorpusError(f"decoded {count} frames, the index says {n_frames}", path=path)
