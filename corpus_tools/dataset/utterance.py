"""One utterance of a release: its files and the arrays they hold.

An :class:`Utterance` wraps one row of the index (``utterances.parquet``); every reader
opens its file only when called, checks the columns it needs, and returns a bundle from
:mod:`corpus_tools.dataset.arrays`. The markers and head pose are read by the stages'
own readers (:func:`corpus_tools.products.read_markers` and ``read_headpose``), the
face table with ``pyarrow.parquet.ParquetFile`` (not ``read_table``, which imports
``pyarrow.dataset`` for nothing a one-file read needs), columns become numpy arrays
through :func:`corpus_tools.products.arrow_to_numpy`. Values are the stored ones,
unconverted (float32 markers, int16 audio by default), so a user sees exactly what the
release holds; every array returned is the caller's to write into.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from corpus_tools.checks import check_option
from corpus_tools.dataset.arrays import Audio, FaceMotion, HeadPose, Markers, Pose, Video
from corpus_tools.errors import CorpusError

_POSE = ("qw", "qx", "qy", "qz", "tx", "ty", "tz", "rms_mm", "n_refs", "valid")


def _read_table(path: Path, columns: tuple[str, ...], what: str, uid: str) -> Any:
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not path.is_file():
        raise CorpusError(f"{what} file not found", path=path, item=uid)
    try:
        table = pq.ParquetFile(path).read()
    except (OSError, pa.ArrowException) as exc:
        raise CorpusError(
            f"cannot read the {what} file ({exc})", path=path, item=uid
        ) from None
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise CorpusError(
            f"not a {what} table: missing column(s) {', '.join(missing)}",
            path=path,
            item=uid,
        )
    return table


def _np(table: Any, name: str) -> np.ndarray:
    """A table column as a numpy array the caller may write into."""
    from corpus_tools.products import arrow_to_numpy

    return np.require(arrow_to_numpy(table.column(name)), requirements="W")


_T = TypeVar("_T")


def _for_item(read: Callable[[Path], _T], path: Path, item: str) -> _T:
    """``read(path)``, its refusal naming the utterance too."""
    try:
        return read(path)
    except CorpusError as exc:
        raise CorpusError(exc.message, path=exc.path, item=item) from None


class Utterance:
    """One row of the index and readers for its files.

    Attributes from the index are plain properties (``utterance_id``, ``speaker``,
    ``pattern``, ``item_id``, ``category``, ``text``, ``n_video_frames``,
    ``n_mocap_frames``, ``n_audio_samples``, ``duration_s``); ``record`` is the whole row.
    """

    def __init__(self, record: dict[str, Any], data_dir: Path) -> None:
        self.record = dict(record)
        self.data_dir = data_dir

    def __repr__(self) -> str:
        return f"Utterance({self.utterance_id!r})"

    def __getattr__(self, name: str) -> Any:
        record = self.__dict__.get("record", {})
        if name in record:
            return record[name]
        raise AttributeError(name)

    def path(self, kind: str) -> Path:
        """The file of one kind: ``video``, ``audio``, ``mocap``, ``markers``,
        ``headpose``, ``face``, ``face_glb`` or ``video_mp4`` (the proxy)."""
        rel = self.record.get(f"{kind}_path")
        if rel is None and kind == "video_mp4":
            rel = f"{self.speaker}/{self.pattern}/video_mp4/{self.item_id}.mp4"
        if rel is None:
            raise CorpusError(
                f"no {kind} file for this utterance (the index's {kind}_path is empty;"
                " the forehead pattern has no markers and no face files)",
                item=self.utterance_id,
            )
        return self.data_dir / str(rel)

    @property
    def mp4_path(self) -> Path | None:
        """The MP4 proxy (H.264 + the corpus audio), or None when the release has none."""
        path = self.path("video_mp4")
        return path if path.is_file() else None

    def audio(self, dtype: str = "int16") -> Audio:
        """The WAV's samples, ``(n_samples, channels)``: ``dtype`` int16 (as stored) or
        float32/float64 (scaled to [-1, 1) by soundfile)."""
        import soundfile

        path = self.path("audio")
        if not path.is_file():
            raise CorpusError("audio file not found", path=path, item=self.utterance_id)
        try:
            samples, rate = soundfile.read(path, dtype=dtype, always_2d=True)
        except (RuntimeError, soundfile.LibsndfileError) as exc:
            raise CorpusError(f"cannot read audio ({exc})", path=path) from None
        return Audio(samples, int(rate))

    def video(self, source: str = "auto") -> Video:
        """The picture: ``source`` ``auto`` (MP4 proxy if present, else DV), ``mp4`` or
        ``dv``. Decoding happens when :meth:`Video.frames` is iterated."""
        check_option("video source", source, ("auto", "mp4", "dv"))
        mp4 = self.mp4_path
        if source == "mp4" and mp4 is None:
            raise CorpusError(
                "the release has no MP4 proxy",
                path=self.path("video_mp4"),
                item=self.utterance_id,
            )
        path = mp4 if (mp4 is not None and source != "dv") else self.path("video")
        return Video(int(self.n_video_frames), path)

    def video_frames(self, source: str = "auto"):
        """Shortcut: iterate the decoded RGB frames (:meth:`video`)."""
        return self.video(source).frames()

    def markers(self) -> Markers:
        """The normalized markers as ``(frames, markers, 3)`` with names and masks."""
        from corpus_tools.products import read_markers

        path = self.path("markers")
        m = _for_item(lambda p: read_markers(p, dtype=np.float32), path, self.utterance_id)
        if not m.regions:
            raise CorpusError(
                "not a markers table: missing column(s) region",
                path=path,
                item=self.utterance_id,
            )
        return Markers(
            names=m.markers,
            regions=m.regions,
            frame=m.frames,
            time_s=m.time_s,
            points_mm=m.positions_mm,
            valid=m.valid,
            filled=m.filled,
        )

    def headpose(self) -> HeadPose:
        """Head and neck pose per mocap frame (``lab = R(q) @ head + t``)."""
        from corpus_tools.products import read_headpose

        table = _for_item(read_headpose, self.path("headpose"), self.utterance_id)

        def pose(prefix: str) -> Pose:
            get = {c: _np(table, prefix + c) for c in _POSE}
            return Pose(
                quaternion=np.stack([get[c] for c in ("qw", "qx", "qy", "qz")], axis=-1),
                translation_mm=np.stack([get[c] for c in ("tx", "ty", "tz")], axis=-1),
                rms_mm=get["rms_mm"],
                n_refs=get["n_refs"],
                valid=get["valid"],
            )

        return HeadPose(_np(table, "frame"), _np(table, "time_s"), pose(""), pose("neck_"))

    def face(self) -> FaceMotion:
        """Per-vertex face motion, ``(frames, vertices, 3)`` mm."""
        path = self.path("face")
        table = _read_table(
            path, ("frame", "time_s", "vertex", "dx", "dy", "dz"), "face", self.utterance_id
        )
        frame = _np(table, "frame")
        vertex = _np(table, "vertex")
        n_vertices = int(vertex.max()) + 1 if vertex.size else 0
        n_frames = table.num_rows // max(n_vertices, 1)
        if n_frames * n_vertices != table.num_rows or not np.array_equal(
            vertex, np.tile(np.arange(n_vertices), n_frames)
        ):
            raise CorpusError("face rows are not frames x vertices in order", path=path)
        d = np.stack([_np(table, c) for c in ("dx", "dy", "dz")], axis=-1)
        return FaceMotion(
            frame=frame[::n_vertices].copy(),
            time_s=_np(table, "time_s")[::n_vertices].copy(),
            displacement_mm=d.reshape(n_frames, n_vertices, 3),
            glb_path=self.path("face_glb"),
        )
