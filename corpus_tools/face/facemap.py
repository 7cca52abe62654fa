"""Map marker motion onto a face mesh (the paper's inverse-distance assignment).

Each mesh vertex N takes the motion of its nearest markers M_i, weighted by inverse
distance (ATR 2004, section 4):

    v = Σ_i (M'_i - M_i) · (1 / |N - M_i|) / Σ_j (1 / |N - M_j|),   i, j = 1..n, n = 3

where M_i is the marker's rest position and M'_i its position at the frame. Distances are
measured on the mesh's frontal plane (x, y), as in the paper, where the model was fitted
to a frontal photograph. Two rules keep the mapping from mixing parts of the face that an
opening separates:

- a marker whose straight segment to the vertex (on the frontal plane) crosses a boundary
  edge of the mesh (the mouth, the eyes, the outline) is skipped, and the next nearest
  admissible marker takes its place, so a lower-lip vertex never follows an upper-lip
  marker and an eyelid vertex never follows a marker across the eye. A segment that only
  *starts* on a boundary (a vertex on a rim) does not cross it; one that touches a
  boundary vertex on its way counts as crossing;
- a marker farther than ``max_distance_mm`` (default 35 mm) from the vertex is not a
  candidate. With the full pattern no vertex of the template is that far from its third
  nearest marker, so the rule only matters where markers are absent (see below).

**Candidates.** A marker is a candidate when it is placed on the mesh, belongs to the
pattern in the layout and has a role in ``roles`` (default ``face`` and ``head_ref``: the
forehead, nose-bridge and temple references hardly move in the head frame, and neither
does the skin under them). Neck markers are left out: they live in the neck frame.
Markers absent from the pattern (the other half of the face in the ``half`` pattern) are
simply not candidates.

**Vertices with no admissible marker** (in the ``half`` pattern, the far side of the
face beyond ``max_distance_mm`` of every midline and captured-side marker) get no motion:
NaN in the per-vertex Parquet, the rest position in the ``.glb``, and they are counted in
``face_vertices_without_marker``. A vertex that coincides with a marker (distance < 1 µm)
takes that marker's motion alone.

**Missing marker data.** Motion is position minus rest, per marker and frame. A marker
sample that is NaN or not ``valid`` carries no motion at that frame: the vertex's weights
are renormalised over its markers that have data (the same formula with the sums over
those markers only). When none of a vertex's markers has data the vertex motion is NaN at
that frame (the ``.glb`` interpolates such samples in time, see
:mod:`corpus_tools.face.gltf`).

The assignment (which markers, which weights) depends only on the mesh, the placement and
the pattern, so it is computed once (:func:`assign_markers`) as a sparse matrix W
(n_vertices × n_markers); the motion of every frame is then two matrix products
(:func:`map_motion`).

Products per utterance (:func:`facemap_utterance`)
--------------------------------------------------
``face/<item>.parquet``: the per-vertex motion, tidy, one row group, zstd::

    utterance_id  string   <speaker>-<pattern>-<item>
    frame         int32    0-based mocap frame of the clip (as in markers/<item>.parquet)
    time_s        float64  frame · 1001/120000 s from the clip start
    vertex        int32    0-based vertex index: OBJ vertex ``vertex + 1`` of the mesh
    dx, dy, dz    float32  displacement from the mesh's rest position, mm, head frame
                           (rounded to multiples of 2⁻¹² mm); NaN = no motion known

Rows are ordered by frame then vertex, every vertex at every frame, so
``df[["dx", "dy", "dz"]].to_numpy().reshape(n_frames, n_vertices, 3)`` is the motion
array; the animated position of vertex i is ``mesh vertex i + (dx, dy, dz)``. The schema
metadata key ``corpus_tools.facemap`` holds JSON provenance: mesh and placement file names
and SHA-256, layout, pattern, ``n_neighbours``, ``max_distance_mm``, ``rest``
("reference" or "placement"), ``n_vertices``, ``unmapped_vertices`` (indices), units.

``face/<item>.glb``: the same motion as a glTF 2.0 morph-target animation
(:mod:`corpus_tools.face.gltf`), lasting n_frames · 1001/120000 s. Its reconstruction error
against the Parquet is reported in the summary record (:class:`FaceSummary`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import scipy.sparse as sp

from corpus_tools.atomic import atomic_path
from corpus_tools.errors import CorpusError
from corpus_tools.face import gltf
from corpus_tools.face.mesh import FaceMesh, Placement, boundary_edges
from corpus_tools.headmotion import reference
from corpus_tools.products import MarkerFrames, numpy_to_arrow, repeated_string
from corpus_tools.session.layout import Layout
from corpus_tools.textio import read_json, read_tsv

N_NEIGHBOURS = 3
MAX_DISTANCE_MM = 35.0
CANDIDATE_ROLES = ("face", "head_ref")
MOCAP_PERIOD_S = 1001 / 120000  # 4 mocap frames per NTSC video frame
QUANTUM_MM = 2.0**-12
"""Vertex motion is rounded to multiples of this (0.24 µm) before it is stored: exact in
float32 below 2 m, 400× below the markers' noise, and it halves the Parquet size (the
noise-level mantissa bits do not compress)."""
_COINCIDENT_MM = 1e-3
_EPS = 1e-9


@dataclass(frozen=True, eq=False)
class Assignment:
    """Which markers move each vertex, with which weights.

    Attributes
    ----------
    markers
        Candidate marker names; the columns of ``weights``.
    weights
        Sparse (n_vertices, n_markers) float64 CSR matrix; each row holds the
        normalised inverse-distance weights of the vertex's markers (summing to 1), or
        is empty for a vertex with no admissible marker.
    n_neighbours
        Markers per vertex asked for (3 in the paper).
    max_distance_mm
        Candidates farther than this (frontal plane, mm) were not considered; None for
        no limit.
    """

    markers: tuple[str, ...]
    weights: sp.csr_array
    n_neighbours: int
    max_distance_mm: float | None

    @property
    def n_vertices(self) -> int:
        return int(self.weights.shape[0])

    @property
    def unmapped(self) -> np.ndarray:
        """Indices (int64) of the vertices with no admissible marker."""
        return np.flatnonzero(np.diff(self.weights.indptr) == 0)

    def neighbours(self, vertex: int) -> list[tuple[str, float]]:
        """The (marker, weight) pairs of one vertex, heaviest first."""
        lo, hi = self.weights.indptr[vertex], self.weights.indptr[vertex + 1]
        cols, w = self.weights.indices[lo:hi], self.weights.data[lo:hi]
        order = np.lexsort((cols, -w))
        return [(self.markers[cols[i]], float(w[i])) for i in order]


def candidate_markers(
    layout: Layout,
    placement: Placement,
    pattern: str,
    roles: Sequence[str] = CANDIDATE_ROLES,
) -> tuple[str, ...]:
    """Placed markers of ``pattern`` whose role is in ``roles``, in placement order.

    Raises
    ------
    CorpusError
        If the placement names a marker the layout does not have (a typo would otherwise
        silently drop a marker), or if the pattern leaves no candidate (the ``forehead``
        pattern has no face markers: the facemap stage is not run for it).
    """
    by_name = {m.name: m for m in layout.markers}
    unknown = [n for n in placement.markers if n not in by_name]
    if unknown:
        raise CorpusError(
            f"placement names marker(s) not in layout {layout.name!r}: "
            + ", ".join(unknown[:5])
            + (" …" if len(unknown) > 5 else "")
        )
    in_pattern = set(layout.for_pattern(pattern).names)
    chosen = tuple(
        n for n in placement.markers if n in in_pattern and by_name[n].role in roles
    )
    if not any(by_name[n].role == "face" for n in chosen):
        raise CorpusError(
            f"pattern {pattern!r} has no face marker placed on the mesh "
            "(the forehead pattern measures head motion only; facemap is not run for it)"
        )
    return chosen


def crossing_mask(
    start_xy: np.ndarray, ends_xy: np.ndarray, edges_a: np.ndarray, edges_b: np.ndarray
) -> np.ndarray:
    """Which segments start→end cross at least one edge a→b (frontal plane).

    Parameters
    ----------
    start_xy
        Shape (2,): the common start (a vertex), mm.
    ends_xy
        Shape (n, 2): segment ends (markers), mm.
    edges_a, edges_b
        Shape (e, 2): edge end points (boundary edges), mm.

    Returns
    -------
    numpy.ndarray
        Shape (n,), bool. An intersection counts when it lies strictly inside the
        segment (not at its start or end) and anywhere on the closed edge, so a segment
        from a rim vertex does not cross the rim it starts on, while one passing through
        a boundary vertex does. A segment collinear with an edge and overlapping it
        counts as crossing.
    """
    r = ends_xy - start_xy  # (n, 2)
    s = edges_b - edges_a  # (e, 2)
    q = edges_a - start_xy  # (e, 2)
    den = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]  # (n, e)
    qxs = q[None, :, 0] * s[None, :, 1] - q[None, :, 1] * s[None, :, 0]  # (1, e)
    qxr = q[None, :, 0] * r[:, None, 1] - q[None, :, 1] * r[:, None, 0]  # (n, e)
    scale = np.abs(r[:, None, 0] * s[None, :, 0] + r[:, None, 1] * s[None, :, 1]) + 1.0
    parallel = np.abs(den) <= _EPS * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        t = qxs / den
        u = qxr / den
    hit = ~parallel & (t > _EPS) & (t < 1 - _EPS) & (u >= -_EPS) & (u <= 1 + _EPS)
    # collinear overlap: the edge lies on the segment's line and their spans overlap
    collinear = parallel & (np.abs(qxr) <= _EPS * (np.abs(r).sum(axis=1)[:, None] + 1.0))
    if collinear.any():
        rr = (r**2).sum(axis=1)[:, None] + _EPS
        ta = (q[None, :, 0] * r[:, None, 0] + q[None, :, 1] * r[:, None, 1]) / rr
        qb = edges_b - start_xy
        tb = (qb[None, :, 0] * r[:, None, 0] + qb[None, :, 1] * r[:, None, 1]) / rr
        lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
        hit |= collinear & (hi > _EPS) & (lo < 1 - _EPS)
    return hit.any(axis=1)


def assign_markers(
    mesh: FaceMesh,
    placement: Placement,
    candidates: Sequence[str],
    *,
    n_neighbours: int = N_NEIGHBOURS,
    max_distance_mm: float | None = MAX_DISTANCE_MM,
) -> Assignment:
    """Choose each vertex's markers and inverse-distance weights (see the module doc).

    Parameters
    ----------
    mesh
        The face mesh (its boundary edges are the openings and the outline).
    placement
        Marker positions on the mesh, mm; only their (x, y) are used.
    candidates
        Names of the markers that may be chosen (:func:`candidate_markers`).
    n_neighbours
        Markers per vertex (3 in the paper).
    max_distance_mm
        Markers farther than this from the vertex are not candidates; None for no limit.

    Returns
    -------
    Assignment
        Columns in the order of ``candidates``.
    """
    if n_neighbours < 1:
        raise CorpusError(f"n_neighbours must be at least 1, got {n_neighbours}")
    names = tuple(candidates)
    missing = [n for n in names if n not in placement.markers]
    if missing:
        raise CorpusError(f"candidate marker(s) not in the placement: {', '.join(missing)}")
    mk = np.array([placement.position(n)[:2] for n in names], dtype=np.float64)
    vxy = mesh.vertices_mm[:, :2]
    be = boundary_edges(mesh.triangles)
    ea, eb = vxy[be[:, 0]], vxy[be[:, 1]]
    rows, cols, vals = [], [], []
    for v in range(mesh.n_vertices):
        d = np.hypot(mk[:, 0] - vxy[v, 0], mk[:, 1] - vxy[v, 1])
        order = np.lexsort((np.arange(d.size), d))  # nearest first, ties by column
        if max_distance_mm is not None:
            order = order[d[order] <= max_distance_mm]
        if order.size == 0:
            continue
        if d[order[0]] < _COINCIDENT_MM:
            rows.append(v)
            cols.append(int(order[0]))
            vals.append(1.0)
            continue
        blocked = crossing_mask(vxy[v], mk[order], ea, eb)
        chosen = order[~blocked][:n_neighbours]
        if chosen.size == 0:
            continue
        inv = 1.0 / d[chosen]
        w = inv / inv.sum()
        rows += [v] * chosen.size
        cols += chosen.tolist()
        vals += w.tolist()
    weights = sp.csr_array(
        (
            np.array(vals, dtype=np.float64),
            (np.array(rows, dtype=np.int64), np.array(cols)),
        ),
        shape=(mesh.n_vertices, len(names)),
    )
    weights.sort_indices()
    return Assignment(names, weights, n_neighbours, max_distance_mm)


def assignment_for_pattern(
    mesh: FaceMesh,
    placement: Placement,
    layout: Layout,
    pattern: str,
    *,
    roles: Sequence[str] = CANDIDATE_ROLES,
    n_neighbours: int = N_NEIGHBOURS,
    max_distance_mm: float | None = MAX_DISTANCE_MM,
) -> Assignment:
    """:func:`assign_markers` over the :func:`candidate_markers` of ``pattern``."""
    names = candidate_markers(layout, placement, pattern, roles)
    return assign_markers(
        mesh, placement, names, n_neighbours=n_neighbours, max_distance_mm=max_distance_mm
    )


def map_motion(assignment: Assignment, motion_mm: np.ndarray) -> np.ndarray:
    """Vertex motion from marker motion, frame by frame.

    Parameters
    ----------
    assignment
        From :func:`assign_markers`.
    motion_mm
        Shape (n_frames, n_markers, 3): marker position minus rest, mm, in the order of
        ``assignment.markers``; NaN where a marker has no data at a frame.

    Returns
    -------
    numpy.ndarray
        Shape (n_frames, n_vertices, 3), float64, C-contiguous, mm: Σ w_i m_i / Σ w_i
        over the vertex's markers with data at that frame; NaN where none has data or
        the vertex has no marker.
    """
    m = np.asarray(motion_mm, dtype=np.float64)
    if m.ndim != 3 or m.shape[1] != len(assignment.markers) or m.shape[2] != 3:
        raise CorpusError(
            f"motion must have shape (n_frames, {len(assignment.markers)}, 3), "
            f"got {m.shape}"
        )
    n_frames, n_markers, _ = m.shape
    have = _finite_xyz(m)  # (F, M)
    # one sparse product for the three coordinates and the weight sum: the right-hand
    # side is (M, 4, F) so each marker's row is contiguous; Σ_j w_vj x_j is summed in
    # the same order as four separate products, so the values are the same
    rhs = np.empty((n_markers, 4, n_frames))
    rhs[:, :3, :] = m.transpose(1, 2, 0)
    np.copyto(rhs[:, :3, :], 0.0, where=~have.T[:, None, :])
    rhs[:, 3, :] = have.T
    w = assignment.weights
    acc = (w @ rhs.reshape(n_markers, 4 * n_frames)).reshape(w.shape[0], 4, n_frames)
    n_vertices = w.shape[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = acc[:, :3, :] / acc[:, 3:, :]  # (V, 3, F)
    np.copyto(ratio, np.nan, where=acc[:, 3:, :] <= _EPS)  # cheaper than a mask index
    # one 2-D transposed copy into (F, V, 3): cheaper than dividing through a 3-D view
    flat = np.ascontiguousarray(ratio.reshape(n_vertices * 3, n_frames).T)
    return flat.reshape(n_frames, n_vertices, 3)


def _finite_xyz(a: np.ndarray) -> np.ndarray:
    """``np.isfinite(a).all(axis=-1)`` for a last axis of 3, without the slow reduction."""
    return np.isfinite(a[..., 0]) & np.isfinite(a[..., 1]) & np.isfinite(a[..., 2])


# --------------------------------------------------------------------------- inputs


def read_rest_positions(
    path: str | Path, pattern: str | None = None
) -> dict[str, np.ndarray]:
    """Rest (neutral-face) marker positions, mm, head frame, from a file.

    The normal input is the reference JSON of ``corpus-tools reference``
    (:func:`corpus_tools.headmotion.reference.load_reference`; its ``rest.markers`` are each
    marker's median position over the reference take, head frame). If ``pattern`` is
    given, a reference built for another pattern is refused.

    Also accepted, for hand-made or synthetic data: a JSON object mapping marker →
    ``[x, y, z]``, at the top level or under one of the keys ``rest_mm``, ``markers_mm``,
    ``markers``, ``positions_mm``, ``reference_mm`` (which may instead hold a list of
    records ``{"marker"|"name": …, "x_mm"|"x": …, …}``); a Parquet or TSV table with a
    ``marker`` (or ``name``) column and ``x_mm, y_mm, z_mm`` (or ``x, y, z``).
    Markers without a finite position are left out (they then carry no motion).
    """
    path = Path(path)
    if not path.is_file():
        raise CorpusError("reference file not found", path=path)
    suffix = path.suffix.lower()
    if suffix == ".parquet":
        try:
            records = pq.read_table(path).to_pylist()
        except (pa.ArrowInvalid, OSError) as exc:
            raise CorpusError(f"not a readable Parquet file ({exc})", path=path) from None
        return _rest_from_records(records, path)
    if suffix in (".tsv", ".txt"):
        return _rest_from_records(read_tsv(path, ()), path)
    doc = read_json(path, "reference")
    if isinstance(doc, dict) and doc.get("format") == reference.FORMAT:
        ref = reference.load_reference(path)
        if pattern is not None and ref.pattern != pattern:
            raise CorpusError(
                f"reference was built for pattern {ref.pattern!r}, not {pattern!r}",
                path=path,
            )
        return _finite(dict(zip(ref.rest_markers, ref.rest_mm, strict=True)))
    return _rest_from_json(doc, path)


_REST_KEYS = ("rest_mm", "markers_mm", "markers", "positions_mm", "reference_mm")


def _rest_from_json(doc: object, path: Path) -> dict[str, np.ndarray]:
    if isinstance(doc, dict):
        for key in _REST_KEYS:
            if key in doc:
                return _rest_from_json(doc[key], path)
        if doc and all(_is_xyz(v) for v in doc.values()):
            return _finite(
                {str(k): np.asarray(v, dtype=np.float64) for k, v in doc.items()}
            )
    if isinstance(doc, list) and all(isinstance(r, dict) for r in doc):
        return _rest_from_records(doc, path)
    raise CorpusError(
        "no rest positions found: expected {marker: [x, y, z]} (optionally under "
        f"one of {', '.join(_REST_KEYS)}) or a list of marker records",
        path=path,
    )


def _is_xyz(v: object) -> bool:
    return (
        isinstance(v, list | tuple)
        and len(v) == 3
        and all(isinstance(c, int | float) or c is None for c in v)
    )


def _rest_from_records(records: Sequence[Mapping[str, Any]], path: Path) -> dict:
    out: dict[str, np.ndarray] = {}
    for i, rec in enumerate(records):
        name = rec.get("marker", rec.get("name"))
        cols = ("x_mm", "y_mm", "z_mm") if "x_mm" in rec else ("x", "y", "z")
        try:
            xyz = np.array([float(rec[c]) for c in cols], dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            raise CorpusError(
                "rest record needs a marker name and x, y, z (or x_mm, y_mm, z_mm)",
                path=path,
                item=f"record {i + 1}",
            ) from None
        if name is None:
            raise CorpusError(
                "rest record has no marker name", path=path, item=f"record {i + 1}"
            )
        out[str(name)] = xyz
    return _finite(out)


def _finite(rest: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: v for k, v in rest.items() if v.shape == (3,) and np.isfinite(v).all()}


def marker_motion(
    frames: MarkerFrames, rest_mm: Mapping[str, np.ndarray], names: Sequence[str]
) -> np.ndarray:
    """Marker motion (position minus rest), shape (n_frames, len(names), 3), mm.

    NaN where the marker has no data at a frame, and for a marker without a rest
    position (its motion is unknown, so it carries none).
    """
    pos = frames.select(names)
    unknown = np.full(3, np.nan)
    rest = np.array([rest_mm.get(n, unknown) for n in names], dtype=np.float64).reshape(
        len(names), 3
    )
    return pos - rest[None, :, :]


# --------------------------------------------------------------------------- outputs


FACE_SCHEMA = pa.schema(
    [
        pa.field("utterance_id", pa.string(), nullable=False),
        pa.field("frame", pa.int32(), nullable=False),
        pa.field("time_s", pa.float64(), nullable=False),
        pa.field("vertex", pa.int32(), nullable=False),
        pa.field("dx", pa.float32()),
        pa.field("dy", pa.float32()),
        pa.field("dz", pa.float32()),
    ]
)


def vertex_motion_table(
    utterance_id: str,
    frames: np.ndarray,
    time_s: np.ndarray,
    motion_mm: np.ndarray,
    metadata: Mapping[str, object] | None = None,
) -> pa.Table:
    """The per-vertex motion as a tidy table (:data:`FACE_SCHEMA`).

    One row per (frame, vertex), ordered by frame then vertex, so that
    ``df[["dx", "dy", "dz"]].to_numpy().reshape(n_frames, n_vertices, 3)`` gives the
    motion array back. ``dx, dy, dz``: vertex displacement from the mesh's rest position,
    mm, head frame; NaN where the vertex has no motion (see the module doc).
    ``metadata`` is stored as JSON under the schema key ``corpus_tools.facemap``.
    """
    n_frames, n_vertices, _ = motion_mm.shape
    flat = motion_mm.reshape(-1, 3).astype(np.float32)
    columns = [
        repeated_string(utterance_id, n_frames * n_vertices),
        numpy_to_arrow(np.repeat(np.asarray(frames, dtype=np.int32), n_vertices)),
        numpy_to_arrow(np.repeat(np.asarray(time_s, dtype=np.float64), n_vertices)),
        numpy_to_arrow(np.tile(np.arange(n_vertices, dtype=np.int32), n_frames)),
        numpy_to_arrow(flat[:, 0]),
        numpy_to_arrow(flat[:, 1]),
        numpy_to_arrow(flat[:, 2]),
    ]
    schema = FACE_SCHEMA
    if metadata is not None:
        schema = schema.with_metadata(
            {"corpus_tools.facemap": json.dumps(metadata, sort_keys=True)}
        )
    return pa.Table.from_arrays(columns, schema=schema)


def write_vertex_motion(table: pa.Table, path: str | Path) -> None:
    """Write the table (zstd, one row group, byte-deterministic) atomically."""
    with atomic_path(path) as tmp:
        pq.write_table(
            table,
            tmp,
            compression="zstd",
            row_group_size=max(1, table.num_rows),
            use_byte_stream_split=["dx", "dy", "dz"],
            use_dictionary=["utterance_id"],
        )


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file (recorded in the Parquet metadata to tie it to its mesh)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# --------------------------------------------------------------------------- one utterance


@dataclass(frozen=True)
class FaceSummary:
    """Per-utterance facts for the utterance index (one record of the summary JSON).

    Attributes
    ----------
    utterance_id
        ``<speaker>-<pattern>-<item>``.
    face_pca_components
        Principal components (morph targets besides ``offset``) in the ``.glb``.
    face_recon_rms_mm, face_recon_max_mm
        Error of the ``.glb`` against the displacements it encodes, mm (RMS and maximum
        over frames and vertices of the Euclidean error).
    face_recon_bound_mm
        The bound the clip was built to (``facemap.max_error_mm``): ``face_recon_max_mm``
        is at most this unless the component cap was reached.
    face_vertices_without_marker
        Vertices with no admissible marker (no motion at all).
    face_missing_fraction
        Fraction of (frame, vertex) samples of the mapped vertices whose motion is NaN in
        the Parquet (all of the vertex's markers missing at that frame).
    """

    utterance_id: str
    face_pca_components: int
    face_recon_rms_mm: float
    face_recon_max_mm: float
    face_vertices_without_marker: int
    face_missing_fraction: float
    face_recon_bound_mm: float = 0.1

    @property
    def within_bound(self) -> bool:
        """Whether the ``.glb`` met its bound (False only when the cap was reached)."""
        return self.face_recon_max_mm <= self.face_recon_bound_mm

    def as_record(self) -> dict[str, object]:
        return {
            "utterance_id": self.utterance_id,
            "face_pca_components": self.face_pca_components,
            "face_recon_rms_mm": round(self.face_recon_rms_mm, 6),
            "face_recon_max_mm": round(self.face_recon_max_mm, 6),
            "face_recon_bound_mm": self.face_recon_bound_mm,
            "face_vertices_without_marker": self.face_vertices_without_marker,
            "face_missing_fraction": round(self.face_missing_fraction, 6),
        }


def fill_for_playback(motion_mm: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """Finite displacements for the ``.glb``, shape as ``motion_mm`` (F, V, 3), mm.

    A player needs a value at every frame: a vertex's NaN samples are linearly
    interpolated in time between its neighbouring samples with data (held constant
    before the first and after the last), and a vertex with no data at all stays at
    rest (0). When nothing needs filling, the result may be ``motion_mm`` itself
    (float64, C order), not a copy.
    """
    motion = np.ascontiguousarray(motion_mm, dtype=np.float64)
    bad = ~_finite_xyz(motion)  # (F, V)
    if not bad.any():
        return motion
    out = motion.copy()
    for v in np.flatnonzero(bad.any(axis=0)):
        good = ~bad[:, v]
        if not good.any():
            out[:, v] = 0.0
            continue
        for k in range(3):
            out[:, v, k] = np.interp(time_s, time_s[good], out[good, v, k])
    return out


def facemap_utterance(
    frames: MarkerFrames,
    mesh: FaceMesh,
    assignment: Assignment,
    rest_mm: Mapping[str, np.ndarray],
    parquet_path: str | Path,
    glb_path: str | Path,
    *,
    max_error_mm: float = 0.1,
    max_components: int = 512,
    metadata: Mapping[str, object] | None = None,
) -> FaceSummary:
    """Map one utterance and write its ``face/<item>.parquet`` and ``face/<item>.glb``.

    Parameters
    ----------
    frames
        The utterance's normalized markers (:func:`corpus_tools.products.read_markers`).
    mesh, assignment
        The face model and its assignment for the utterance's pattern.
    rest_mm
        Rest position per marker, mm, head frame (the speaker's reference pose).
    max_error_mm, max_components
        PCA bound and cap for the ``.glb`` (:func:`corpus_tools.face.gltf.pca_morph_clip`).
    metadata
        Provenance stored in the Parquet schema metadata and in the ``.glb`` asset
        extras (mesh name and hash, pattern, …).
    """
    motion = map_motion(assignment, marker_motion(frames, rest_mm, assignment.markers))
    motion /= QUANTUM_MM  # in place: same values as np.round(m / q) * q
    np.round(motion, out=motion)
    motion *= QUANTUM_MM
    unmapped = assignment.unmapped
    mapped = np.ones(mesh.n_vertices, dtype=bool)
    mapped[unmapped] = False
    nan = ~_finite_xyz(motion)
    n_mapped = int(mapped.sum()) * motion.shape[0]
    missing = float(nan[:, mapped].sum() / n_mapped) if n_mapped else 0.0
    meta = dict(metadata or {})
    meta.update(
        {
            "units": "mm",
            "frame": "head (template head frame: +x speaker's left, +y up, +z forward)",
            "n_vertices": mesh.n_vertices,
            "unmapped_vertices": unmapped.tolist(),
        }
    )
    table = vertex_motion_table(
        frames.utterance_id, frames.frames, frames.time_s, motion, meta
    )
    clip = gltf.pca_morph_clip(
        fill_for_playback(motion, frames.time_s),
        max_error_mm=max_error_mm,
        max_components=max_components,
    )
    period = (
        float(np.median(np.diff(frames.time_s)))
        if frames.time_s.size > 1
        else MOCAP_PERIOD_S
    )
    extras = {
        "utterance_id": frames.utterance_id,
        "source": meta,
        "face_pca_components": clip.n_components,
        "face_recon_rms_mm": round(clip.rms_mm, 6),
        "face_recon_max_mm": round(clip.max_mm, 6),
        "face_recon_bound_mm": max_error_mm,
        "mocap_period_s": period,
    }
    data = gltf.glb_bytes(
        mesh.vertices_mm / gltf.MM_PER_M,
        mesh.triangles,
        clip,
        frames.time_s,
        period_s=period,
        name=frames.utterance_id,
        extras=extras,
    )
    write_vertex_motion(table, parquet_path)
    gltf.write_glb(glb_path, data)
    return FaceSummary(
        frames.utterance_id,
        clip.n_components,
        clip.rms_mm,
        clip.max_mm,
        int(unmapped.size),
        missing,
        float(max_error_mm),
    )
