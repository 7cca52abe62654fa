"""Face meshes: the default template mesh, OBJ reading and writing, marker placements.

The facemap stage animates a triangle mesh with the motion of the markers (see
:mod:`corpus_tools.face.facemap`). It needs two things per speaker: a **mesh** whose
triangles share vertices and edges, with the mouth and both eyes *open* (holes), so that
the rims of the openings are boundary edges (edges used by one triangle only); and a
**placement**: where each marker sits on that mesh. Both are plain files
(``config/face/README.md`` documents them) so a speaker's config can point to its own mesh
and placement.

All coordinates are millimetres in the template head frame of
:mod:`corpus_tools.session.layout`: origin at the midpoint of the two temple markers, +x
towards the speaker's left, +y up, +z forward (out of the face); the frontal plane is (x,
y).

The default model is generated here (and committed as ``config/face/template.obj`` and
``config/face/template_placement.tsv``; ``tests/test_facemap.py`` checks that the
committed files equal what :func:`template_mesh` and :func:`template_placement` produce):

- the outline runs a few millimetres outside the face-contour markers, from the forehead
  (above the four forehead markers) round the temples, cheeks and jaw to under the chin;
- the mouth opening is a lens between the upper- and lower-lip markers, its corners just
  inside the lip-corner markers; each eye opening is an ellipse inside the eye-contour
  markers;
- vertices are spread with a density that is highest on the rims (about 3 mm apart) and
  falls off to about 9 mm on the forehead and cheeks, by a few rounds of a spring
  relaxation (after Persson and Strang's *distmesh*) from a seeded start, then Delaunay
  triangulated on the frontal plane;
- depth comes from the same analytic surface that made the layout's template positions
  (:func:`template_surface_z`, the ``face_z`` of ``tools/make_config_tables.py``
  recentred), so the layout's markers lie on that surface and within about a millimetre
  of the mesh.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.session.layout import Layout
from corpus_tools.textio import read_marker_rows

PLACEMENT_COLUMNS = ("marker", "x_mm", "y_mm", "z_mm")

# Template geometry (mm, template head frame). See the module docstring.
_TEMPLE_Y0_MM = 10.0  # the layout generator's y of the temples (its recentring offset)
MOUTH_CENTRE_MM = (0.0, -66.0)
MOUTH_HALF_WIDTH_MM = 23.0
MOUTH_HALF_HEIGHT_MM = 3.0
EYE_CENTRES_MM = ((33.0, 8.0), (-33.0, 8.0))  # speaker's left, right
EYE_SEMI_AXES_MM = (12.0, 4.0)
# Outline control points of the speaker's left half, from the top of the forehead
# down round the temple and jaw to under the chin (mirrored for the right half).
_OUTLINE_LEFT_MM = (
    (0.0, 63.0),
    (20.0, 62.0),
    (40.0, 58.0),
    (55.0, 50.0),
    (66.0, 37.0),
    (73.0, 20.0),
    (76.0, 2.0),
    (79.0, -17.0),
    (78.0, -38.0),
    (74.0, -60.0),
    (66.0, -80.0),
    (53.0, -95.0),
    (31.0, -106.0),
    (0.0, -111.0),
)
_RIM_SPACING_MM = 3.0
_OUTLINE_SPACING_MM = 8.0
_H_MIN_MM = 3.0
_H_MAX_MM = 11.0
_H_GROWTH = 0.4  # spacing grows by this many mm per mm of distance from a rim
_H_NOSE_MM = 4.0  # spacing on the nose ridge, where the surface bends most
_NOSE_RIDGE_Y_MM = (12.0, -42.0)
_SEED = 2004


@dataclass(frozen=True, eq=False)
class FaceMesh:
    """A triangle mesh of the face.

    Attributes
    ----------
    vertices_mm
        Vertex positions, shape (n_vertices, 3), float64, mm, template head frame.
    triangles
        Vertex indices, shape (n_triangles, 3), int64, counter-clockwise seen from +z
        (the front), so a renderer's default back-face culling shows the face.
    name
        A label (the file stem for a mesh read from disk).
    """

    vertices_mm: np.ndarray
    triangles: np.ndarray
    name: str = "mesh"

    @property
    def n_vertices(self) -> int:
        return int(self.vertices_mm.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])


@dataclass(frozen=True, eq=False)
class Placement:
    """Where each marker sits on a mesh.

    Attributes
    ----------
    markers
        Marker names, in file order.
    positions_mm
        Shape (n_markers, 3), float64, mm, in the mesh's frame.
    """

    markers: tuple[str, ...]
    positions_mm: np.ndarray

    def position(self, name: str) -> np.ndarray:
        """The (3,) position of one marker, mm."""
        return self.positions_mm[self.markers.index(name)]


@dataclass(frozen=True)
class MeshStats:
    """What a mesh is made of (for reports and checks)."""

    n_vertices: int
    n_triangles: int
    n_edges: int
    n_boundary_edges: int
    n_boundary_loops: int
    boundary_loop_sizes: tuple[int, ...]
    min_edge_mm: float
    max_edge_mm: float


# --------------------------------------------------------------------------- topology


def mesh_edges(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges and how many triangles use each.

    Returns
    -------
    edges
        Shape (n_edges, 2), int64, each row sorted (low index first), rows sorted.
    counts
        Shape (n_edges,), int64: 1 for a boundary edge, 2 for an interior one.
    """
    tri = np.asarray(triangles, dtype=np.int64)
    pairs = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    pairs.sort(axis=1)
    edges, counts = np.unique(pairs, axis=0, return_counts=True)
    return edges, counts


def boundary_edges(triangles: np.ndarray) -> np.ndarray:
    """Edges used by exactly one triangle, shape (n, 2), int64 (sorted rows)."""
    edges, counts = mesh_edges(triangles)
    return edges[counts == 1]


def boundary_loops(triangles: np.ndarray) -> list[list[int]]:
    """The closed chains of boundary edges, each as a list of vertex indices.

    Loops are listed from the largest (the outline of a face mesh) to the smallest, each
    starting at its lowest vertex index, so the result is deterministic.

    Raises
    ------
    CorpusError
        If a boundary vertex has more than two boundary edges (two openings touching at
        one vertex), where a loop is not well defined.
    """
    neighbours: dict[int, list[int]] = defaultdict(list)
    for a, b in boundary_edges(triangles).tolist():
        neighbours[a].append(b)
        neighbours[b].append(a)
    bad = sorted(v for v, n in neighbours.items() if len(n) != 2)
    if bad:
        raise CorpusError(
            f"boundary is not a set of simple loops at vertex {bad[0] + 1} "
            f"({len(neighbours[bad[0]])} boundary edges meet there)"
        )
    loops = []
    unvisited = set(neighbours)
    while unvisited:
        start = min(unvisited)
        loop = [start]
        prev, cur = -1, start
        while True:
            a, b = sorted(neighbours[cur])
            nxt = a if a != prev else b
            if nxt == start:
                break
            loop.append(nxt)
            prev, cur = cur, nxt
        unvisited -= set(loop)
        loops.append(loop)
    loops.sort(key=lambda lp: (-len(lp), lp[0]))
    return loops


def mesh_stats(mesh: FaceMesh) -> MeshStats:
    """Counts and edge lengths of ``mesh`` (edge lengths in 3-D, mm)."""
    edges, counts = mesh_edges(mesh.triangles)
    loops = boundary_loops(mesh.triangles)
    lengths = np.linalg.norm(
        mesh.vertices_mm[edges[:, 0]] - mesh.vertices_mm[edges[:, 1]], axis=1
    )
    return MeshStats(
        n_vertices=mesh.n_vertices,
        n_triangles=mesh.n_triangles,
        n_edges=int(edges.shape[0]),
        n_boundary_edges=int((counts == 1).sum()),
        n_boundary_loops=len(loops),
        boundary_loop_sizes=tuple(len(lp) for lp in loops),
        min_edge_mm=float(lengths.min()),
        max_edge_mm=float(lengths.max()),
    )


def check_mesh(mesh: FaceMesh, path: str | Path | None = None) -> None:
    """Refuse a mesh the mapping cannot use.

    A usable mesh has finite vertices, triangles whose indices exist, no degenerate
    triangle (zero area on the frontal plane, where the mapping works) and no edge shared
    by more than two triangles (else "boundary edge" has no meaning).
    """
    v, t = mesh.vertices_mm, mesh.triangles
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3:
        raise CorpusError(
            f"need at least 3 vertices of 3 coordinates, got {v.shape}", path=path
        )
    if not np.isfinite(v).all():
        bad = int(np.flatnonzero(~np.isfinite(v).all(axis=1))[0])
        raise CorpusError("vertex is not finite", path=path, item=f"vertex {bad + 1}")
    if t.ndim != 2 or t.shape[1] != 3 or t.shape[0] < 1:
        raise CorpusError(f"need at least one triangle, got shape {t.shape}", path=path)
    if t.min() < 0 or t.max() >= v.shape[0]:
        raise CorpusError(f"triangle vertex index out of range 1..{v.shape[0]}", path=path)
    area = _signed_area_xy(v, t)
    if (np.abs(area) < 1e-9).any():
        bad = int(np.flatnonzero(np.abs(area) < 1e-9)[0])
        raise CorpusError(
            "degenerate triangle (zero area on the frontal x-y plane)",
            path=path,
            item=f"face {bad + 1}",
        )
    edges, counts = mesh_edges(t)
    if (counts > 2).any():
        a, b = edges[np.argmax(counts > 2)] + 1
        raise CorpusError(
            f"edge {a}-{b} is shared by more than two triangles (non-manifold)", path=path
        )


def _signed_area_xy(v: np.ndarray, t: np.ndarray) -> np.ndarray:
    p0, p1, p2 = v[t[:, 0], :2], v[t[:, 1], :2], v[t[:, 2], :2]
    d1, d2 = p1 - p0, p2 - p0
    return 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


# --------------------------------------------------------------------------- OBJ


def read_obj(path: str | Path) -> FaceMesh:
    """Read a Wavefront OBJ mesh (mm, template head frame).

    Uses the ``v`` and ``f`` records; ``vt``, ``vn``, groups, materials and smoothing
    records are ignored. Face records may use ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn``
    and negative (relative) indices; a polygon with more than three corners is split into
    a fan of triangles. The mesh is checked by :func:`check_mesh`.
    """
    path = Path(path)
    if not path.is_file():
        raise CorpusError("mesh file not found", path=path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise CorpusError(f"not a UTF-8 OBJ file ({exc.reason})", path=path) from None
    vertices: list[tuple[float, float, float]] = []
    faces: list[tuple[int, int, int]] = []
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.split()
        where = f"line {number}"
        if fields[0] == "v":
            if len(fields) not in (4, 5, 7):
                raise CorpusError(
                    f"vertex needs 3 coordinates: {raw!r}", path=path, item=where
                )
            try:
                vertices.append((float(fields[1]), float(fields[2]), float(fields[3])))
            except ValueError:
                raise CorpusError(
                    f"vertex coordinate is not a number: {raw!r}", path=path, item=where
                ) from None
        elif fields[0] == "f":
            if len(fields) < 4:
                raise CorpusError(
                    f"face needs at least 3 vertices: {raw!r}", path=path, item=where
                )
            corners = []
            for ref in fields[1:]:
                try:
                    k = int(ref.split("/", 1)[0])
                except ValueError:
                    raise CorpusError(
                        f"face vertex {ref!r} is not an index", path=path, item=where
                    ) from None
                idx = k - 1 if k > 0 else len(vertices) + k
                if k == 0 or not 0 <= idx < len(vertices):
                    raise CorpusError(
                        f"face vertex {k} refers to no vertex defined so far "
                        f"({len(vertices)} vertices)",
                        path=path,
                        item=where,
                    )
                corners.append(idx)
            if len(set(corners)) != len(corners):
                raise CorpusError(f"face repeats a vertex: {raw!r}", path=path, item=where)
            faces.extend(
                (corners[0], corners[i], corners[i + 1]) for i in range(1, len(corners) - 1)
            )
    if not vertices or not faces:
        raise CorpusError("OBJ file has no vertices or no faces", path=path)
    mesh = FaceMesh(
        np.array(vertices, dtype=np.float64), np.array(faces, dtype=np.int64), path.stem
    )
    check_mesh(mesh, path)
    return mesh


def format_obj(mesh: FaceMesh, header: str = "") -> str:
    """The OBJ text of ``mesh``: vertices with 3 decimals (mm), 1-based triangles."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
    lines += [f"v {x:.3f} {y:.3f} {z:.3f}" for x, y, z in mesh.vertices_mm.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.triangles.tolist()]
    return "\n".join(lines) + "\n"


def write_obj(mesh: FaceMesh, path: str | Path, header: str = "") -> None:
    """Write ``mesh`` as OBJ (atomically); see :func:`format_obj`."""
    write_text_atomic(path, format_obj(mesh, header))


# --------------------------------------------------------------------------- placement


def read_placement(path: str | Path) -> Placement:
    """Read a placement table: ``marker``, ``x_mm``, ``y_mm``, ``z_mm`` (tab-separated)."""
    path = Path(path)
    names: list[str] = []
    positions = []
    for _row, name, xyz in read_marker_rows(path, PLACEMENT_COLUMNS, "marker"):
        names.append(name)
        positions.append(xyz)
    if not names:
        raise CorpusError("placement table has no markers", path=path)
    return Placement(tuple(names), np.array(positions, dtype=np.float64))


def format_placement(placement: Placement) -> str:
    """The TSV text of ``placement`` (positions with 2 decimals, mm)."""
    lines = ["\t".join(PLACEMENT_COLUMNS)]
    for name, (x, y, z) in zip(
        placement.markers, placement.positions_mm.tolist(), strict=True
    ):
        lines.append(f"{name}\t{x:.2f}\t{y:.2f}\t{z:.2f}")
    return "\n".join(lines) + "\n"


def write_placement(placement: Placement, path: str | Path) -> None:
    """Write ``placement`` as TSV (atomically)."""
    write_text_atomic(path, format_placement(placement))


def template_placement(
    layout: Layout, roles: tuple[str, ...] = ("face", "head_ref")
) -> Placement:
    """The default placement: the layout's template positions of its face markers.

    Head references on the face (forehead, nose bridge, temples) are included: in the
    head frame they hardly move, which is what the skin around them does too. Neck
    markers are left out: they are normalized in the neck frame, not the head frame, and
    the template mesh stops at the chin.
    """
    chosen = layout.names_with_role(*roles)
    return Placement(chosen, layout.template(chosen))


def surface_offset_mm(mesh: FaceMesh, points_mm: np.ndarray) -> np.ndarray:
    """Depth of each point above the mesh along z, mm (NaN where outside the mesh).

    The mapping works on the frontal plane, so a placement is "on the mesh" when its
    (x, y) falls in a triangle and its z matches the mesh's z there. Shape (n,).
    """
    pts = np.asarray(points_mm, dtype=np.float64)
    v, t = mesh.vertices_mm, mesh.triangles
    out = np.full(pts.shape[0], np.nan)
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    for i, p in enumerate(pts):
        l1, l2, l3 = _barycentric_xy(p[:2], a[:, :2], b[:, :2], c[:, :2])
        inside = (l1 >= -1e-9) & (l2 >= -1e-9) & (l3 >= -1e-9)
        if inside.any():
            k = int(np.flatnonzero(inside)[0])
            z = l1[k] * a[k, 2] + l2[k] * b[k, 2] + l3[k] * c[k, 2]
            out[i] = p[2] - z
    return out


def _barycentric_xy(
    p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v0, v1 = b - a, c - a
    v2 = p - a
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    l2 = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / den
    l3 = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / den
    return 1.0 - l2 - l3, l2, l3


# --------------------------------------------------------------------------- template


def template_surface_z(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Depth (mm) of the template face surface at frontal positions ``x``, ``y`` (mm).

    The ``face_z`` of ``tools/make_config_tables.py`` (which placed the layout's
    template markers), vectorised and expressed in the recentred head frame, so the
    layout's markers lie exactly on it. Only the face part (above the neck) is used.
    """
    x = np.asarray(x, dtype=np.float64)
    yo = np.asarray(y, dtype=np.float64) + _TEMPLE_Y0_MM  # the generator's own y

    def raw(xx: np.ndarray, yy: np.ndarray) -> np.ndarray:
        half_width = np.where(yy > -70, 80.0, 80.0 - (-70.0 - yy) * 0.45)
        depth = np.where(yy > -60, 92.0, 92.0 - (-60.0 - yy) * 0.35)
        z = depth * np.sqrt(np.maximum(0.05, 1 - (xx / half_width) ** 2))
        ridge = 8.0 + 14.0 * np.minimum(1.0, (12 - yy) / 40.0)
        z = z + np.where((yy > -36) & (yy < 12), ridge * np.exp(-((xx / 10.0) ** 2)), 0.0)
        z = z + 6.0 * np.exp(-((xx / 18.0) ** 2) - ((yy + 56.0) / 8.0) ** 2)
        z = z - 6.0 * np.exp(
            -(((np.abs(xx) - 33.0) / 12.0) ** 2) - ((yy - 18.0) / 7.0) ** 2
        )
        return z

    z0 = raw(np.array(68.0), np.array(_TEMPLE_Y0_MM))
    return raw(x, yo) - z0


def _mouth_rim(spacing_mm: float) -> np.ndarray:
    """Closed polyline (n, 2) of the mouth opening, counter-clockwise, no repeat.

    A lens: y = centre ± half_height·(1 - (x/half_width)²), both corners are vertices.
    """
    cx, cy = MOUTH_CENTRE_MM
    a, h = MOUTH_HALF_WIDTH_MM, MOUTH_HALF_HEIGHT_MM
    xs = np.linspace(-a, a, 801)
    lower = _resample_open(
        np.column_stack([cx + xs, cy - h * (1 - (xs / a) ** 2)]), spacing_mm
    )
    upper = _resample_open(
        np.column_stack([cx - xs, cy + h * (1 - (xs / a) ** 2)]), spacing_mm
    )
    # lower lip rim from the right corner (-x) to the left, then the upper back
    return np.concatenate([lower, upper[1:-1]])


def _resample_open(dense: np.ndarray, spacing_mm: float) -> np.ndarray:
    """Points at equal arc length along an open polyline, both ends included."""
    seg = np.linalg.norm(np.diff(dense, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(1, round(s[-1] / spacing_mm))
    targets = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack(
        [np.interp(targets, s, dense[:, 0]), np.interp(targets, s, dense[:, 1])]
    )


def _eye_rim(centre: tuple[float, float], spacing_mm: float) -> np.ndarray:
    a, b = EYE_SEMI_AXES_MM
    th = np.linspace(0.0, 2 * np.pi, 801)[:-1]
    dense = np.column_stack([centre[0] + a * np.cos(th), centre[1] + b * np.sin(th)])
    return _resample_closed(dense, spacing_mm, anchor=0)


def _outline(spacing_mm: float) -> np.ndarray:
    left = np.array(_OUTLINE_LEFT_MM)
    right = left[-2:0:-1] * [-1.0, 1.0]
    # counter-clockwise seen from +z: top centre -> speaker's right (-x) -> chin -> left
    ring = np.concatenate([left[:1], right[::-1], left[:0:-1]])
    from scipy.interpolate import splev, splprep  # template generation only

    tck, _ = splprep([ring[:, 0], ring[:, 1]], s=0, per=1)
    u = np.linspace(0.0, 1.0, 4001)[:-1]
    xs, ys = splev(u, tck)
    return _resample_closed(np.column_stack([xs, ys]), spacing_mm, anchor=0)


def _resample_closed(dense: np.ndarray, spacing_mm: float, anchor: int) -> np.ndarray:
    """Points at equal arc length along a closed polyline, starting at ``dense[anchor]``."""
    pts = np.roll(dense, -anchor, axis=0)
    closed = np.vstack([pts, pts[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(3, round(s[-1] / spacing_mm))
    targets = np.arange(n) * (s[-1] / n)
    return np.column_stack(
        [np.interp(targets, s, closed[:, 0]), np.interp(targets, s, closed[:, 1])]
    )


def _inside_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test, vectorised over points (n, 2)."""
    x, y = points[:, 0][:, None], points[:, 1][:, None]
    x1, y1 = poly[:, 0][None, :], poly[:, 1][None, :]
    x2, y2 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    crosses = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    return (crosses & (x < xint)).sum(axis=1) % 2 == 1


def template_mesh() -> FaceMesh:
    """Generate the default face mesh (deterministic).

    Returns a mesh of about 750 triangles whose boundary is four loops: the face
    outline, the mouth opening and the two eye openings (see the module docstring).
    """
    from scipy.spatial import cKDTree  # here: reading a mesh needs no scipy.spatial

    outline = _outline(_OUTLINE_SPACING_MM)
    holes = [_mouth_rim(_RIM_SPACING_MM)] + [
        _eye_rim(c, _RIM_SPACING_MM) for c in EYE_CENTRES_MM
    ]
    fixed = np.concatenate([outline, *holes])
    rim_pts = np.concatenate(holes)
    rim_tree = cKDTree(rim_pts)

    ridge = np.column_stack(
        [np.zeros(31), np.linspace(_NOSE_RIDGE_Y_MM[0], _NOSE_RIDGE_Y_MM[1], 31)]
    )
    ridge_tree = cKDTree(ridge)

    def size(p: np.ndarray) -> np.ndarray:
        """Wanted edge length (mm) at points p (n, 2): fine on rims and the nose."""
        d_rim, _ = rim_tree.query(p)
        d_nose, _ = ridge_tree.query(p)
        h = np.minimum(_H_MIN_MM + _H_GROWTH * d_rim, _H_NOSE_MM + _H_GROWTH * d_nose)
        return np.minimum(_H_MAX_MM, h)

    def in_domain(p: np.ndarray) -> np.ndarray:
        ok = _inside_polygon(p, outline)
        for hole in holes:
            ok &= ~_inside_polygon(p, hole)
        return ok

    # seeded start: a fine hexagonal grid thinned to the wanted density
    rng = np.random.default_rng(_SEED)
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    step = _H_MIN_MM
    ys = np.arange(lo[1], hi[1], step * math.sqrt(3) / 2)
    rows = []
    for i, y in enumerate(ys):
        xs = np.arange(lo[0] + (i % 2) * step / 2, hi[0], step)
        rows.append(np.column_stack([xs, np.full(xs.size, y)]))
    p = np.concatenate(rows)
    p = p[in_domain(p)]
    keep = rng.random(p.shape[0]) < (_H_MIN_MM / size(p)) ** 2
    p = p[keep]
    fixed_tree = cKDTree(fixed)
    d_fixed, _ = fixed_tree.query(p)
    p = p[d_fixed > 0.6 * size(p)]

    # spring relaxation (distmesh): bars push apart until near their wanted length
    n_fixed = fixed.shape[0]
    for _ in range(60):
        allp = np.concatenate([fixed, p])
        tri = _domain_triangles(allp, in_domain)
        bars = np.unique(
            np.sort(
                np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1
            ),
            axis=0,
        )
        vec = allp[bars[:, 0]] - allp[bars[:, 1]]
        length = np.hypot(vec[:, 0], vec[:, 1])
        want = size(0.5 * (allp[bars[:, 0]] + allp[bars[:, 1]]))
        # fsum, not ndarray.sum: exact, so the result does not depend on SIMD reduction
        # order and the generated file is the same on every machine
        want = want * 1.2 * math.sqrt(math.fsum(length**2) / math.fsum(want**2))
        force = np.maximum(want - length, 0.0)
        fvec = (force / length)[:, None] * vec
        move = np.zeros_like(allp)
        np.add.at(move, bars[:, 0], fvec)
        np.add.at(move, bars[:, 1], -fvec)
        newp = p + 0.2 * move[n_fixed:]
        ok = in_domain(newp)
        d_new, _ = fixed_tree.query(newp)
        ok &= d_new > 0.45 * size(newp)
        p = np.where(ok[:, None], newp, p)

    allp = np.round(np.concatenate([fixed, p]), 3)  # the file's precision, mm
    tri = _domain_triangles(allp, in_domain)
    _check_rims(tri, [outline, *holes])
    # orient counter-clockwise seen from +z
    area = _signed_area_xy(np.column_stack([allp, np.zeros(len(allp))]), tri)
    tri = np.where((area < 0)[:, None], tri[:, [0, 2, 1]], tri)
    # drop vertices no triangle uses, renumber, and sort triangles for a stable file
    used = np.unique(tri)
    remap = np.full(allp.shape[0], -1)
    remap[used] = np.arange(used.size)
    allp, tri = allp[used], remap[tri]
    rot = np.argmin(tri, axis=1)
    tri = np.stack([np.roll(t, -r) for t, r in zip(tri, rot, strict=True)])
    tri = tri[np.lexsort(tri.T[::-1])]
    xy = allp
    verts = np.column_stack([xy, np.round(template_surface_z(xy[:, 0], xy[:, 1]), 3)])
    mesh = FaceMesh(verts + 0.0, tri.astype(np.int64), "template")
    check_mesh(mesh)
    return mesh


def _check_rims(tri: np.ndarray, rings: list[np.ndarray]) -> None:
    """The boundary must be exactly the outline and the rims, in order (generator check).

    The rings' points are the first vertices, ring after ring; Delaunay triangulation
    does not force their edges, so this checks that it kept every one of them and made
    no other boundary edge.
    """
    want = set()
    start = 0
    for ring in rings:
        n = ring.shape[0]
        idx = np.arange(start, start + n)
        want |= {tuple(sorted(e)) for e in zip(idx, np.roll(idx, -1), strict=True)}
        start += n
    got = {tuple(e) for e in boundary_edges(tri).tolist()}
    if got != want:
        raise RuntimeError(
            f"template mesh boundary differs from its rims: {len(want - got)} rim edges "
            f"missing, {len(got - want)} extra boundary edges (adjust the spacing)"
        )


def _domain_triangles(points: np.ndarray, in_domain) -> np.ndarray:
    from scipy.spatial import Delaunay

    tri = Delaunay(points).simplices
    centroids = points[tri].mean(axis=1)
    return tri[in_domain(centroids)].astype(np.int64)


def write_template_files(directory: str | Path, layout: Layout) -> tuple[Path, Path]:
    """Regenerate ``template.obj`` and ``template_placement.tsv`` in ``directory``."""
    directory = Path(directory)
    mesh = template_mesh()
    obj = directory / "template.obj"
    tsv = directory / "template_placement.tsv"
    write_obj(mesh, obj, header=TEMPLATE_OBJ_HEADER)
    write_placement(template_placement(layout), tsv)
    return obj, tsv


TEMPLATE_OBJ_HEADER = (
    "corpus-tools default face mesh (generated by corpus_tools.facemesh.template_mesh)\n"
    "units: mm; frame: template head frame (+x speaker's left, +y up, +z forward)\n"
    "boundary loops: face outline, mouth opening, left eye, right eye"
)
