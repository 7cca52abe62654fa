"""Ground-truth tables of the sample session (what the tests measure the pipeline against).

``<out>/truth/`` holds:

* ``sync.tsv``: ``pattern, take, dat, offset_s, drift_ppm``; ``dat`` is the tape name (its
  file is ``<pattern>/dat/<dat>.wav``), ``offset_s`` the DAT time (s, DAT clock, from DAT
  sample 0) of the take's first DV frame, ``drift_ppm`` the DAT clock rate against the
  video clock (:func:`corpus_tools.sample.acoustics.dat_offset_s`);
* ``<pattern>/<take>_pose.parquet``: one row per mocap frame of the take's C3D:
  ``mocap_frame`` (int32), head pose ``qw, qx, qy, qz, tx, ty, tz`` and torso (neck) pose
  ``nqw .. ntz`` (float64), with ``lab = R(q) @ p + t`` in mm, ``qw >= 0``;
* ``<pattern>/<take>_markers.parquet``: tidy, frame-major in layout order:
  ``mocap_frame`` (int32), ``marker`` (string), ``x, y, z`` (float64, mm; the true
  noiseless position, in the head frame for head and face markers and in the neck frame
  for neck markers) and ``occluded`` (bool: NaN in the C3D);
* ``<pattern>/readings.tsv``: one row per reading and per skipped script entry, in
  order: ``take``, ``script_index`` (0-based row of the take in ``script.tsv``),
  ``item_id``, ``kind`` (``full``, ``false_start`` or ``skipped``), ``onset_s`` and
  ``offset_s`` (true speech onset and offset, s since the take's first DV frame on the
  video clock, from :func:`corpus_tools.sample.events.sound_span`; empty when
  skipped) and ``valid`` (1 for the last complete reading of the item in the take,
  the one ``cuts.tsv`` cuts; else 0);
* ``<pattern>/noises.tsv``: ``take``, ``kind`` (``breath``, ``smack``, ``cough``,
  ``creak``), ``onset_s``, ``offset_s`` (same clock and definition);
* ``session.json``: seed, speaker, frames and timing conventions, every take (timecodes,
  frame counts, items with their speech times) and every tape.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from scipy.spatial.transform import Rotation

from corpus_tools.atomic import atomic_path, write_text_atomic

READINGS_COLUMNS = (
    "take",
    "script_index",
    "item_id",
    "kind",
    "onset_s",
    "offset_s",
    "valid",
)
NOISES_COLUMNS = ("take", "kind", "onset_s", "offset_s")
_POSE_COLUMNS = ("qw", "qx", "qy", "qz", "tx", "ty", "tz")


def quaternions(r: np.ndarray) -> np.ndarray:
    """Quaternions ``(n, 4)`` ``w, x, y, z`` (``w >= 0``) of rotations ``(n, 3, 3)``."""
    xyzw = Rotation.from_matrix(r).as_quat()
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    return np.where(q[:, :1] < 0, -q, q)


def rotation_from_quaternions(q: np.ndarray) -> np.ndarray:
    """``(n, 3, 3)`` rotations of ``(n, 4)`` quaternions ``w, x, y, z``."""
    return Rotation.from_quat(np.concatenate([q[:, 1:], q[:, :1]], axis=1)).as_matrix()


def pose_table(
    head_r: np.ndarray, head_t_mm: np.ndarray, torso_r: np.ndarray, torso_t_mm: np.ndarray
) -> pa.Table:
    """The pose truth of one take (rows = mocap frames 0..n-1)."""
    n = head_r.shape[0]
    cols: dict[str, Any] = {"mocap_frame": pa.array(np.arange(n, dtype=np.int32))}
    for prefix, r, t in (("", head_r, head_t_mm), ("n", torso_r, torso_t_mm)):
        values = np.concatenate([quaternions(r), t], axis=1)
        for k, c in enumerate(_POSE_COLUMNS):
            cols[prefix + c] = pa.array(np.ascontiguousarray(values[:, k]))
    return pa.table(cols)


def write_table(path: Path, table: pa.Table) -> None:
    """Write a Parquet table atomically (zstd, deterministic bytes)."""
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


class MarkerTruthWriter:
    """Stream the tidy marker truth of a take into Parquet, one row group per chunk."""

    SCHEMA = pa.schema(
        [
            ("mocap_frame", pa.int32()),
            ("marker", pa.string()),
            ("x", pa.float64()),
            ("y", pa.float64()),
            ("z", pa.float64()),
            ("occluded", pa.bool_()),
        ]
    )

    def __init__(self, tmp_path: Path, names: tuple[str, ...]):
        self._writer = pq.ParquetWriter(tmp_path, self.SCHEMA, compression="zstd")
        self._names = np.array(names, dtype=object)

    def write(self, first_frame: int, local_mm: np.ndarray, occluded: np.ndarray) -> None:
        """Append frames ``first_frame ..`` : ``local_mm`` ``(n, m, 3)``, ``occluded``
        ``(n, m)``."""
        n, m, _ = local_mm.shape
        frames = np.repeat(np.arange(first_frame, first_frame + n, dtype=np.int32), m)
        flat = local_mm.reshape(n * m, 3)
        table = pa.table(
            {
                "mocap_frame": pa.array(frames),
                "marker": pa.array(np.tile(self._names, n), type=pa.string()),
                "x": pa.array(np.ascontiguousarray(flat[:, 0])),
                "y": pa.array(np.ascontiguousarray(flat[:, 1])),
                "z": pa.array(np.ascontiguousarray(flat[:, 2])),
                "occluded": pa.array(occluded.reshape(-1)),
            },
            schema=self.SCHEMA,
        )
        self._writer.write_table(table)

    def close(self) -> None:
        self._writer.close()


def write_tsv(path: Path, header: tuple[str, ...], rows: list[tuple[Any, ...]]) -> None:
    """A tab-separated table with ``\\n`` line ends, floats in full precision."""

    def fmt(v: Any) -> str:
        return repr(float(v)) if isinstance(v, float | np.floating) else str(v)

    lines = ["\t".join(header)] + ["\t".join(fmt(v) for v in row) for row in rows]
    write_text_atomic(path, "\n".join(lines) + "\n")


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Pretty JSON, keys in insertion order, ``\\n`` at the end."""
    write_text_atomic(path, json.dumps(data, indent=2, ensure_ascii=False) + "\n")
