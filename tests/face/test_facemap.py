"""Face mapping: template mesh, boundary-aware inverse-distance assignment, outputs, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from corpus_tools.cli import main
from corpus_tools.errors import CorpusError
from corpus_tools.face import facemap, gltf
from corpus_tools.face import mesh as facemesh
from corpus_tools.face.mesh import FaceMesh, Placement
from corpus_tools.headmotion import reference
from corpus_tools.products import read_markers
from corpus_tools.session.layout import read_layout

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "config" / "layouts" / "atr137.tsv"
OBJ = ROOT / "config" / "face" / "template.obj"
PLACEMENT = ROOT / "config" / "face" / "template_placement.tsv"
PERIOD_S = 1001 / 120000


@pytest.fixture(scope="module")
def layout():
    return read_layout(LAYOUT)


@pytest.fixture(scope="module")
def mesh():
    return facemesh.read_obj(OBJ)


@pytest.fixture(scope="module")
def placement():
    return facemesh.read_placement(PLACEMENT)


@pytest.fixture(scope="module")
def full(mesh, placement, layout):
    return facemap.assignment_for_pattern(mesh, placement, layout, "full")


@pytest.fixture(scope="module")
def half(mesh, placement, layout):
    return facemap.assignment_for_pattern(mesh, placement, layout, "half")


# --------------------------------------------------------------------------- helpers


def grid_mesh(nx: int, ny: int, step: float, hole_cells=()) -> FaceMesh:
    """A flat grid of (nx × ny) vertices, two triangles per cell, cells in holes removed."""
    xs, ys = np.meshgrid(np.arange(nx) * step, np.arange(ny) * step)
    v = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(nx * ny)])
    tri = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            if (i, j) in hole_cells:
                continue
            a, b, c, d = j * nx + i, j * nx + i + 1, (j + 1) * nx + i + 1, (j + 1) * nx + i
            tri += [(a, b, c), (a, c, d)]
    return FaceMesh(v, np.array(tri, dtype=np.int64), "grid")


def naive_neighbours(mesh, placement, names, vertex, n=3):
    """The paper's rule without the boundary test: the n nearest markers."""
    mk = np.array([placement.position(m)[:2] for m in names])
    d = np.hypot(*(mk - mesh.vertices_mm[vertex, :2]).T)
    return [names[i] for i in np.argsort(d, kind="stable")[:n]]


def synthetic_motion(layout, names, n_frames, seed, noise_mm=0.0):
    """Marker positions (F, M, 3) mm: template + jaw, lip, brow and blink movements."""
    rng = np.random.default_rng(seed)
    by = {m.name: m for m in layout.markers}
    t = np.arange(n_frames) * PERIOD_S
    jaw = 0.5 + 0.5 * np.sin(2 * np.pi * 3.0 * t + rng.uniform(0, 6))
    spread = np.sin(2 * np.pi * 1.1 * t + rng.uniform(0, 6))
    brow = np.clip(np.sin(2 * np.pi * 0.5 * t + rng.uniform(0, 6)), 0, None)
    blink = np.clip(3 * np.sin(2 * np.pi * 0.7 * t) - 2, 0, None)
    pos = np.empty((n_frames, len(names), 3))
    for j, name in enumerate(names):
        m = by[name]
        x, y, z = m.template_mm
        d = np.zeros((n_frames, 3))
        if m.role != "head_ref":
            low = np.clip((-y - 50.0) / 40.0, 0.0, 1.0)  # share of the jaw movement
            if name.startswith("lip_upper") or name == "lip_philtrum":
                low = 0.05
            d[:, 1] -= 8.0 * low * jaw
            d[:, 2] -= 2.0 * low * jaw
            if m.region == "lip":
                d[:, 0] += 0.12 * x * spread
            if m.region == "eyebrow":
                d[:, 1] += 3.0 * brow
            if "upper" in name and m.region == "eye":
                d[:, 1] -= 6.0 * blink
        pos[:, j] = np.array([x, y, z]) + d
    return t, pos + rng.normal(0.0, noise_mm, pos.shape)


def write_markers(path, utterance_id, layout, names, t, pos, valid=None):
    """A markers Parquet as normalize writes it (tidy, frame then layout order)."""
    regions = layout.region_of()
    n_frames, n_markers, _ = pos.shape
    valid = np.ones((n_frames, n_markers), bool) if valid is None else valid
    p = np.where(valid[:, :, None], pos, np.nan).astype(np.float32)
    table = pa.table(
        {
            "utterance_id": pa.array([utterance_id] * (n_frames * n_markers), pa.string()),
            "frame": pa.array(np.repeat(np.arange(n_frames, dtype=np.int32), n_markers)),
            "time_s": pa.array(np.repeat(t, n_markers)),
            "marker": pa.array(list(names) * n_frames).dictionary_encode(),
            "region": pa.array([regions[n] for n in names] * n_frames).dictionary_encode(),
            "x": pa.array(p[:, :, 0].ravel()),
            "y": pa.array(p[:, :, 1].ravel()),
            "z": pa.array(p[:, :, 2].ravel()),
            "filled": pa.array(np.zeros(n_frames * n_markers, bool)),
            "valid": pa.array(valid.ravel()),
        }
    )
    pq.write_table(table, path)


def rim_vertices(mesh, loop_index):
    return facemesh.boundary_loops(mesh.triangles)[loop_index]


# --------------------------------------------------------------------------- template


def test_committed_template_equals_generator(layout):
    generated = facemesh.format_obj(facemesh.template_mesh(), facemesh.TEMPLATE_OBJ_HEADER)
    assert OBJ.read_text(encoding="utf-8") == generated
    placement = facemesh.format_placement(facemesh.template_placement(layout))
    assert PLACEMENT.read_text(encoding="utf-8") == placement


def test_template_topology_and_placement(mesh, placement, layout):
    stats = facemesh.mesh_stats(mesh)
    assert 700 <= stats.n_triangles <= 800
    # the outline, the mouth and the two eyes, and nothing else
    assert stats.n_boundary_loops == 4
    loops = facemesh.boundary_loops(mesh.triangles)
    v = mesh.vertices_mm
    mouth, eye_a, eye_b = (v[lp] for lp in loops[1:])
    assert abs(mouth[:, 0].mean()) < 1 and -70 < mouth[:, 1].mean() < -62
    assert sorted([eye_a[:, 0].mean(), eye_b[:, 0].mean()]) == pytest.approx(
        [-33, 33], abs=1
    )
    # counter-clockwise seen from the front
    p = v[mesh.triangles]
    cross = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (
        p[:, 1, 1] - p[:, 0, 1]
    ) * (p[:, 2, 0] - p[:, 0, 0])
    assert (cross > 0).all()
    # the placement is the layout's template, and lies on the mesh
    assert placement.markers == layout.names_with_role("face", "head_ref")
    np.testing.assert_allclose(
        placement.positions_mm, layout.template(placement.markers), atol=0.005
    )
    offset = facemesh.surface_offset_mm(mesh, placement.positions_mm)
    assert np.isfinite(offset).all(), "every marker falls inside a triangle"
    assert np.sqrt(np.mean(offset**2)) < 1.0 and np.abs(offset).max() < 4.0
    # the analytic surface reproduces the layout's depths (the generator's own face_z)
    z = facemesh.template_surface_z(
        placement.positions_mm[:, 0], placement.positions_mm[:, 1]
    )
    np.testing.assert_allclose(z, placement.positions_mm[:, 2], atol=0.006)


def test_lip_markers_lie_on_their_side_of_the_mouth(mesh, placement):
    """The mouth opening runs between the upper- and the lower-lip markers."""
    loop = mesh.vertices_mm[rim_vertices(mesh, 1)]
    for name in placement.markers:
        if not name.startswith(("lip_upper", "lip_lower")):
            continue
        x, y, _ = placement.position(name)
        near = loop[np.abs(loop[:, 0] - x) < 3.5]
        if name.startswith("lip_upper"):
            assert y > near[:, 1].max() + 1.0, name
        else:
            assert y < near[:, 1].min() - 1.0, name


# --------------------------------------------------------------------------- formula


def test_idw_formula_on_a_hand_made_case():
    mesh = grid_mesh(3, 3, 10.0)  # vertex 4 is the centre (10, 10)
    names = ("a", "b", "c", "d")
    offsets = np.array([[2.0, 0.0], [0.0, 4.0], [-3.0, -4.0], [8.0, 0.0]])  # d: 2, 4, 5, 8
    pos = np.column_stack([np.array([10.0, 10.0]) + offsets, np.zeros(4)])
    placement = Placement(names, pos)
    a = facemap.assign_markers(mesh, placement, names, max_distance_mm=None)
    row = a.weights.toarray()[4]
    inv = np.array([1 / 2, 1 / 4, 1 / 5, 0.0])
    np.testing.assert_allclose(row, inv / inv.sum(), rtol=1e-12)
    assert row[3] == 0.0, "only the 3 nearest markers"
    # motion: v = sum_i (M'_i - M_i) (1/|N - M_i|) / sum_j (1/|N - M_j|)
    rng = np.random.default_rng(1)
    motion = rng.normal(size=(5, 4, 3))
    out = facemap.map_motion(a, motion)
    expected = np.einsum("m,fmk->fk", inv / inv.sum(), motion)
    np.testing.assert_allclose(out[:, 4], expected, rtol=1e-12)
    # a marker without data at a frame: the others' weights are renormalised
    motion[2, 0] = np.nan
    out = facemap.map_motion(a, motion)
    w = np.array([0.0, 1 / 4, 1 / 5, 0.0])  # b and c only
    expected = (w[1] * motion[2, 1] + w[2] * motion[2, 2]) / w.sum()
    np.testing.assert_allclose(out[2, 4], expected, rtol=1e-12)
    # none of the vertex's markers has data: NaN, not a guess
    motion[3, :3] = np.nan
    assert np.isnan(facemap.map_motion(a, motion)[3, 4]).all()


def test_vertex_on_a_marker_takes_it_alone():
    mesh = grid_mesh(3, 3, 10.0)
    placement = Placement(("a", "b"), np.array([[10.0, 10.0, 0.0], [14.0, 10.0, 0.0]]))
    a = facemap.assign_markers(mesh, placement, ("a", "b"))
    assert a.neighbours(4) == [("a", 1.0)]


def test_marker_across_a_hole_is_skipped_for_the_next_admissible():
    # 5 x 4 grid, 10 mm cells; the two middle cells of row 1 are a hole (a "mouth")
    mesh = grid_mesh(5, 4, 10.0, hole_cells={(1, 1), (2, 1)})
    loops = facemesh.boundary_loops(mesh.triangles)
    assert len(loops) == 2
    below = 7  # vertex (20, 10): on the lower rim of the hole
    above = 12  # vertex (20, 20): on the upper rim
    assert mesh.vertices_mm[below, :2].tolist() == [20.0, 10.0]
    names = ("up_1", "up_2", "low_1", "low_2", "low_3")
    pos = np.array(
        [[20.0, 23.0, 0], [26.0, 22.0, 0], [7.0, 3.0, 0], [33.0, 4.0, 0], [36.0, 1.0, 0]]
    )
    placement = Placement(names, pos)
    a = facemap.assign_markers(mesh, placement, names, max_distance_mm=None)
    # the two nearest markers of the lower-rim vertex (13 mm) lie across the hole
    assert naive_neighbours(mesh, placement, names, below)[:2] == ["up_1", "up_2"]
    got = dict(a.neighbours(below))
    assert set(got) == {"low_1", "low_2", "low_3"}
    d = np.hypot(*(pos[2:, :2] - mesh.vertices_mm[below, :2]).T)
    np.testing.assert_allclose(
        [got["low_1"], got["low_2"], got["low_3"]], (1 / d) / (1 / d).sum(), rtol=1e-12
    )
    # from the upper rim, the upper markers are admissible (a segment starting on a
    # rim does not cross it) and the lower ones are not
    assert {m for m, _ in a.neighbours(above)} == {"up_1", "up_2"}


def test_crossing_mask_cases():
    a = np.array([[0.0, 0.0]])
    b = np.array([[10.0, 0.0]])
    start = np.array([5.0, -5.0])
    ends = np.array(
        [
            [5.0, 5.0],  # straight across the edge
            [5.0, -1.0],  # stops short
            [5.0, 0.0],  # ends on the edge: not a crossing (t = 1)
            [25.0, 5.0],  # passes beside the edge (meets y = 0 at x = 15)
            [15.0, 5.0],  # passes through its end point (10, 0): counts
        ]
    )
    np.testing.assert_array_equal(
        facemap.crossing_mask(start, ends, a, b), [True, False, False, False, True]
    )
    # starting on the edge (a rim vertex) does not cross it
    assert not facemap.crossing_mask(np.array([5.0, 0.0]), ends[:1], a, b)[0]
    # collinear overlap counts
    assert facemap.crossing_mask(np.array([-5.0, 0.0]), np.array([[5.0, 0.0]]), a, b)[0]


# --------------------------------------------------------------------------- template rules


LIP_UPPER = ("lip_upper", "lip_philtrum", "nose")
LIP_LOWER = ("lip_lower", "jaw", "contour_chin")


def _lip_vertices(mesh):
    """Lower- and upper-lip vertices: rim vertices off the corners, and the lip band."""
    v = mesh.vertices_mm
    rim = set(rim_vertices(mesh, 1))
    cy = facemesh.MOUTH_CENTRE_MM[1]
    half_w = facemesh.MOUTH_HALF_WIDTH_MM
    rim_lower = [i for i in rim if v[i, 1] < cy - 0.05 and abs(v[i, 0]) < half_w - 0.5]
    rim_upper = [i for i in rim if v[i, 1] > cy + 0.05 and abs(v[i, 0]) < half_w - 0.5]
    band = np.abs(v[:, 0]) < 18
    lower = sorted(
        set(rim_lower)
        | set(np.flatnonzero(band & (v[:, 1] < cy - 3) & (v[:, 1] > -73)).tolist())
    )
    upper = sorted(
        set(rim_upper)
        | set(np.flatnonzero(band & (v[:, 1] > cy + 3) & (v[:, 1] < -59)).tolist())
    )
    return lower, upper


@pytest.mark.parametrize("pattern", ["full", "half"])
def test_lips_never_take_the_other_lips_markers(mesh, placement, layout, pattern, request):
    a = request.getfixturevalue(pattern)
    lower, upper = _lip_vertices(mesh)
    assert len(lower) >= 8 and len(upper) >= 8
    for v in lower:
        names = [m for m, _ in a.neighbours(v)]
        assert names and not any(n.startswith(LIP_UPPER) for n in names), (v, names)
    for v in upper:
        names = [m for m, _ in a.neighbours(v)]
        assert names and not any(n.startswith(LIP_LOWER) for n in names), (v, names)
    # the rule matters: plain nearest-3 would mix the lips for some of these vertices
    naive = [naive_neighbours(mesh, placement, a.markers, v) for v in lower]
    assert any(n.startswith(LIP_UPPER) for names in naive for n in names)


def test_eyelids_never_take_markers_across_the_eye(mesh, placement, full):
    v = mesh.vertices_mm
    mixed_naive = False
    for loop_index in (2, 3):
        rim = rim_vertices(mesh, loop_index)
        cx, cy = v[rim, 0].mean(), v[rim, 1].mean()
        side = "l" if cx > 0 else "r"
        a_axis = facemesh.EYE_SEMI_AXES_MM[0]
        lids = [i for i in rim if abs(v[i, 0] - cx) < a_axis - 1.0]
        upper = [i for i in lids if v[i, 1] > cy]
        lower = [i for i in lids if v[i, 1] < cy]
        assert len(upper) >= 5 and len(lower) >= 5
        below = (f"eye_{side}_lower", f"cheek_{side}", f"nose_{side}")
        above = (f"eye_{side}_upper", f"eyebrow_{side}", "eyebrow_glabella")
        for i in upper:
            names = [m for m, _ in full.neighbours(i)]
            assert not any(n.startswith(below) for n in names), (i, names)
            mixed_naive |= any(
                n.startswith(below)
                for n in naive_neighbours(mesh, placement, full.markers, i)
            )
        for i in lower:
            names = [m for m, _ in full.neighbours(i)]
            assert not any(n.startswith(above) for n in names), (i, names)
            mixed_naive |= any(
                n.startswith(above)
                for n in naive_neighbours(mesh, placement, full.markers, i)
            )
    assert mixed_naive, "the boundary rule is what keeps the lids apart"


def test_full_pattern_maps_every_vertex_with_three_markers(full, mesh):
    counts = np.diff(full.weights.indptr)
    assert (counts == 3).all()
    np.testing.assert_allclose(full.weights.sum(axis=1), 1.0, rtol=1e-12)
    assert full.unmapped.size == 0
    assert not any(n.startswith("neck") for n in full.markers)


def test_half_pattern_uses_only_its_markers(half, mesh, layout):
    in_half = set(layout.for_pattern("half").names)
    assert set(half.markers) <= in_half
    right_face = {m.name for m in layout.markers if m.side == "r" and m.role == "face"}
    assert right_face and not right_face & set(half.markers)
    lost = half.unmapped
    assert lost.size > 0
    # only the far side of the face (speaker's right, -x) goes without markers
    assert (mesh.vertices_mm[lost, 0] < -20).all()
    # every mapped vertex is within the radius of each of its markers
    for v in range(0, mesh.n_vertices, 7):
        for name, _ in half.neighbours(v):
            p = layout.template((name,))[0]
            assert np.hypot(*(p[:2] - mesh.vertices_mm[v, :2])) <= facemap.MAX_DISTANCE_MM


def test_forehead_pattern_is_refused(mesh, placement, layout):
    with pytest.raises(CorpusError, match="forehead"):
        facemap.assignment_for_pattern(mesh, placement, layout, "forehead")


def test_map_motion_matches_a_per_vertex_loop(full):
    rng = np.random.default_rng(3)
    motion = rng.normal(size=(6, len(full.markers), 3))
    motion[rng.random(motion.shape[:2]) < 0.3] = np.nan
    out = facemap.map_motion(full, motion)
    for v in range(0, full.n_vertices, 11):
        for f in range(6):
            pairs = [
                (w, motion[f, full.markers.index(n)])
                for n, w in full.neighbours(v)
                if np.isfinite(motion[f, full.markers.index(n)]).all()
            ]
            if not pairs:
                assert np.isnan(out[f, v]).all()
                continue
            ws = np.array([w for w, _ in pairs])
            expected = sum(w * m for w, m in pairs) / ws.sum()
            np.testing.assert_allclose(out[f, v], expected, rtol=1e-10, atol=1e-12)


def test_map_motion_rounds_as_four_sparse_products(full):
    """One product over (x, y, z, weight) sums in the same order as four separate
    ones: the same floats, bit for bit (so the stored motion keeps its bytes)."""
    rng = np.random.default_rng(4)
    motion = rng.normal(0.0, 3.0, size=(40, len(full.markers), 3))
    motion[rng.random(motion.shape[:2]) < 0.2] = np.nan
    motion[0, 0, 1] = np.inf  # one bad coordinate: the marker carries no motion there
    have = np.isfinite(motion).all(axis=2)
    filled = np.where(have[:, :, None], motion, 0.0)
    w = full.weights
    den = (w @ have.T.astype(np.float64)).T
    num = np.stack([(w @ filled[:, :, k].T).T for k in range(3)], axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        expected = num / den[:, :, None]
    expected[den <= 1e-9] = np.nan
    out = facemap.map_motion(full, motion)
    assert out.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(out, expected)
    assert (np.signbit(out) == np.signbit(expected)).all()


def test_fill_for_playback_interpolates_gaps_in_time():
    """NaN samples become the linear interpolation of their neighbours in time, held
    at the ends; a vertex with no data stays at rest; the input is left as it was."""
    t = np.arange(10) * PERIOD_S
    motion = np.zeros((10, 3, 3))
    motion[:, 0] = np.linspace(0.0, 9.0, 10)[:, None] * [1.0, -2.0, 0.5]
    expected = motion.copy()
    motion[3:6, 0] = np.nan  # inside: linear between frames 2 and 6
    motion[:2, 1] = np.nan  # at the start: held from frame 2
    motion[:, 1][2:] = 4.0
    expected[:, 1] = 4.0
    motion[:, 2] = np.nan  # never seen: rest
    before = motion.copy()
    out = facemap.fill_for_playback(motion, t)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(motion, before)
    clean = np.ones((4, 2, 3))
    np.testing.assert_array_equal(facemap.fill_for_playback(clean, t[:4]), clean)


# --------------------------------------------------------------------------- files


def test_obj_reader_accepts_common_forms_and_refuses_bad_ones(tmp_path):
    good = tmp_path / "quad.obj"
    good.write_text(
        "# a quad and a triangle\nmtllib x.mtl\no thing\n"
        "v 0 0 0\nv 10 0 0\nv 10 10 0\nv 0 10 0\nv 20 0 1.5\n"
        "vt 0 0\nvn 0 0 1\ns off\n"
        "f 1/1/1 2/1/1 3/1/1 4/1/1\nf -4//1 5//1 -3//1\n",
        encoding="utf-8",
    )
    m = facemesh.read_obj(good)
    assert m.n_vertices == 5 and m.n_triangles == 3
    assert m.triangles.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n", encoding="utf-8")
    with pytest.raises(CorpusError, match=r"line 4.*refers to no vertex"):
        facemesh.read_obj(bad)
    bad.write_text("v 0 0 0\nv 1 0 x\n", encoding="utf-8")
    with pytest.raises(CorpusError, match=r"line 2.*not a number"):
        facemesh.read_obj(bad)
    # three triangles on one edge: "boundary" would mean nothing
    bad.write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 1 1 0\nf 1 2 3\nf 1 4 2\nf 1 2 5\n",
        encoding="utf-8",
    )
    with pytest.raises(CorpusError, match="non-manifold"):
        facemesh.read_obj(bad)
    bad.write_text("v 0 0 0\nv 1 0 0\nv 2 0 5\nf 1 2 3\n", encoding="utf-8")
    with pytest.raises(CorpusError, match="degenerate"):
        facemesh.read_obj(bad)


def test_placement_reader_refuses_bad_tables(tmp_path, mesh, layout):
    p = tmp_path / "p.tsv"
    p.write_text(
        "marker\tx_mm\ty_mm\tz_mm\nlip_upper_mid\t0\t-60\t47\nlip_upper_mid\t0\t-60\t47\n",
        encoding="utf-8",
    )
    with pytest.raises(
        CorpusError,
        match=r"line 3: marker .lip_upper_mid. listed twice \(first on line 2\)",
    ):
        facemesh.read_placement(p)
    p.write_text("marker\tx_mm\ty_mm\tz_mm\nlip_uper_mid\t0\t-60\t47\n", encoding="utf-8")
    with pytest.raises(CorpusError, match=r"not in layout.*lip_uper_mid"):
        facemap.candidate_markers(layout, facemesh.read_placement(p), "full")


def shuffled_markers(src, dst, seed, drop=()):
    """The rows of a markers file in random order (several row groups), minus ``drop``."""
    table = pq.read_table(src)
    keep = np.setdiff1d(np.arange(table.num_rows), np.asarray(drop, dtype=np.int64))
    order = np.random.default_rng(seed).permutation(keep)
    table = table.take(pa.array(order))
    pq.write_table(table, dst, row_group_size=max(1, table.num_rows // 3))


def test_marker_reader_gives_the_same_arrays_for_any_row_order(tmp_path, layout):
    """The normalize layout (frame-major grid) is read by reshaping; any other order
    (here shuffled, in three row groups, with two rows missing) by the general path;
    the positions, frames and times agree."""
    names = layout.for_pattern("full").names
    t, pos = synthetic_motion(layout, names, 30, seed=11, noise_mm=0.1)
    valid = np.ones(pos.shape[:2], bool)
    valid[5:9, 3] = False
    grid = tmp_path / "grid.parquet"
    write_markers(grid, "SPK-full-a01", layout, names, t, pos, valid)
    a = read_markers(grid)
    assert a.markers == tuple(names) and a.frames.dtype == np.int32
    assert a.positions_mm.shape == (30, len(names), 3)
    np.testing.assert_array_equal(a.time_s, t)
    expected = np.where(valid[:, :, None], pos.astype(np.float32), np.nan)
    np.testing.assert_array_equal(a.positions_mm, expected)
    region_of = layout.region_of()
    assert a.regions == tuple(region_of[n] for n in names)
    stored = read_markers(grid, dtype=np.float32)  # the stored values, as the loader
    assert stored.positions_mm.dtype == np.float32
    np.testing.assert_array_equal(stored.positions_mm, expected)
    # the utterance id comes from the column statistics; without them, from the rows
    bare = tmp_path / "bare.parquet"
    pq.write_table(pq.read_table(grid), bare, write_statistics=False)
    c = read_markers(bare)
    assert c.utterance_id == a.utterance_id == "SPK-full-a01"
    np.testing.assert_array_equal(c.positions_mm, a.positions_mm)
    n = len(names)
    drop = [2 * n + 7, 20 * n]  # frame 2 marker 7, frame 20 marker 0
    mixed = tmp_path / "mixed.parquet"
    shuffled_markers(grid, mixed, seed=1, drop=drop)
    b = read_markers(mixed)
    assert sorted(b.markers) == sorted(names)
    assert b.regions == tuple(region_of[n] for n in b.markers)
    np.testing.assert_array_equal(b.frames, a.frames)
    np.testing.assert_array_equal(b.time_s, a.time_s)
    got = b.select(names)
    expected[2, 7] = np.nan
    expected[20, 0] = np.nan
    np.testing.assert_array_equal(got, expected)


def test_marker_reader_refusals(tmp_path, layout):
    names = layout.for_pattern("full").names[:5]
    t, pos = synthetic_motion(layout, names, 4, seed=12)
    good = tmp_path / "good.parquet"
    write_markers(good, "SPK-full-a01", layout, names, t, pos)
    table = pq.read_table(good)
    # one frame's rows with two times, in the grid layout and shuffled
    time_s = table.column("time_s").to_numpy().copy()
    time_s[6] += 1e-6
    clash = table.set_column(2, "time_s", pa.array(time_s))
    pq.write_table(clash, tmp_path / "clash.parquet")
    with pytest.raises(CorpusError, match=r"clash\.parquet: a frame has rows with diff"):
        read_markers(tmp_path / "clash.parquet")
    shuffled_markers(tmp_path / "clash.parquet", tmp_path / "clash2.parquet", seed=2)
    with pytest.raises(CorpusError, match="a frame has rows with different time_s"):
        read_markers(tmp_path / "clash2.parquet")
    # a (frame, marker) pair twice
    twice = pa.concat_tables([table, table.slice(7, 1)])
    pq.write_table(twice, tmp_path / "twice.parquet")
    with pytest.raises(CorpusError, match=r"marker '.+' appears twice in frame 1"):
        read_markers(tmp_path / "twice.parquet")
    # two utterances in one file
    other = table.set_column(0, "utterance_id", pa.array(["SPK-full-a02"] * table.num_rows))
    for groups in (None, table.num_rows):  # mixed in one row group; one per group
        pq.write_table(
            pa.concat_tables([table, other]),
            tmp_path / "two.parquet",
            row_group_size=groups,
        )
        with pytest.raises(CorpusError, match="expected one utterance per markers file"):
            read_markers(tmp_path / "two.parquet")


def test_vertex_table_equals_one_built_by_pa_array(tmp_path):
    """Built from buffers, the table (and its Parquet bytes) is what ``pa.array`` of
    each column gives, NaN included."""
    rng = np.random.default_rng(13)
    frames = np.arange(3, 9, dtype=np.int32)
    time_s = frames * PERIOD_S
    motion = np.round(rng.normal(size=(6, 7, 3)) / facemap.QUANTUM_MM) * facemap.QUANTUM_MM
    motion[2, 3] = np.nan
    got = facemap.vertex_motion_table("SPK-full-a01", frames, time_s, motion, {"k": 1})
    flat = motion.reshape(-1, 3).astype(np.float32)
    ref = pa.Table.from_arrays(
        [
            pa.array(["SPK-full-a01"] * 42, pa.string()),
            pa.array(np.repeat(frames, 7)),
            pa.array(np.repeat(time_s, 7)),
            pa.array(np.tile(np.arange(7, dtype=np.int32), 6)),
            *(pa.array(flat[:, k]) for k in range(3)),
        ],
        schema=facemap.FACE_SCHEMA.with_metadata({"corpus_tools.facemap": '{"k": 1}'}),
    )
    assert got.schema.equals(ref.schema, check_metadata=True)
    for name in got.column_names:  # (Table.equals counts NaN as unequal)
        a, b = got.column(name).combine_chunks(), ref.column(name).combine_chunks()
        assert a.null_count == b.null_count == 0
        np.testing.assert_array_equal(
            a.to_numpy(zero_copy_only=False), b.to_numpy(zero_copy_only=False)
        )
    facemap.write_vertex_motion(got, tmp_path / "a.parquet")
    facemap.write_vertex_motion(ref, tmp_path / "b.parquet")
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()


def test_rest_positions_formats(tmp_path):
    a = tmp_path / "a.json"
    a.write_text(json.dumps({"markers": {"m1": [1, 2, 3], "m2": [None, 0, 0]}}))
    rest = facemap.read_rest_positions(a)
    assert list(rest) == ["m1"] and rest["m1"].tolist() == [1, 2, 3]
    b = tmp_path / "b.json"
    b.write_text(
        json.dumps({"rest_mm": [{"marker": "m1", "x_mm": 1, "y_mm": 2, "z_mm": 3}]})
    )
    assert facemap.read_rest_positions(b)["m1"].tolist() == [1, 2, 3]
    c = tmp_path / "c.parquet"
    pq.write_table(pa.table({"marker": ["m1"], "x": [1.0], "y": [2.0], "z": [3.0]}), c)
    assert facemap.read_rest_positions(c)["m1"].tolist() == [1, 2, 3]
    d = tmp_path / "d.json"
    d.write_text(json.dumps({"something": 1}))
    with pytest.raises(CorpusError, match="no rest positions"):
        facemap.read_rest_positions(d)


def test_rest_positions_from_a_reference_file(tmp_path):
    """The normalize stage's reference JSON: its rest medians are the rest pose."""
    group = reference.RefGroup(
        markers=("a", "b", "c"),
        source_file="t01.c3d",
        frame_index=0,
        frame_lab_mm=np.eye(3),
        pose_lab_mm=np.eye(3),
        to_head_rotation=np.eye(3),
        to_head_translation_mm=np.zeros(3),
        template_rms_mm=0.1,
        n_frames_averaged=10,
    )
    rest = np.array([[1.0, 2.0, 3.0], [np.nan, np.nan, np.nan], [4.0, 5.0, 6.0]])
    ref = reference.ReferencePose(
        "SPK", "full", "atr137", group, None, ("m1", "m2", "m3"), rest, {"head": 10}
    )
    path = tmp_path / "reference.json"
    reference.save_reference(ref, path)
    got = facemap.read_rest_positions(path, "full")
    assert sorted(got) == ["m1", "m3"]  # a marker never seen has no rest, hence no motion
    np.testing.assert_array_equal(got["m3"], [4.0, 5.0, 6.0])
    with pytest.raises(CorpusError, match="built for pattern 'full', not 'half'"):
        facemap.read_rest_positions(path, "half")


def test_cli_on_the_template_writes_parquet_glb_and_summary(tmp_path, layout, mesh, full):
    names = layout.for_pattern("full").names
    t, pos = synthetic_motion(layout, names, 150, seed=5, noise_mm=0.02)
    valid = np.ones(pos.shape[:2], bool)
    j = names.index("lip_lower_mid")
    valid[40:80, j] = False  # a long gap in one lip marker
    marker_dir = tmp_path / "markers"
    marker_dir.mkdir()
    write_markers(marker_dir / "a01.parquet", "SPK-full-a01", layout, names, t, pos, valid)
    write_markers(
        marker_dir / "a02.parquet", "SPK-full-a02", layout, names, t[:90], pos[:90]
    )
    rest = {n: layout.template((n,))[0].tolist() for n in names}
    ref = tmp_path / "ref.json"
    ref.write_text(json.dumps({"rest_mm": rest}))
    face = tmp_path / "face"
    summary = tmp_path / "s.json"
    fig = tmp_path / "full.png"
    args = [
        "facemap", "--mesh", str(OBJ), "--placement", str(PLACEMENT),
        "--layout", str(LAYOUT), "--pattern", "full", "--reference", str(ref),
        "--face-dir", str(face),
        "--summary", str(summary), "--figure", str(fig),
        str(marker_dir / "a01.parquet"), str(marker_dir / "a02.parquet"),
    ]  # fmt: skip
    assert main(args) == 0
    records = json.loads(summary.read_text())
    assert [r["utterance_id"] for r in records] == ["SPK-full-a01", "SPK-full-a02"]
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = pq.read_table(face / "a01.parquet")
    assert table.schema.remove_metadata() == facemap.FACE_SCHEMA
    meta = json.loads(table.schema.metadata[b"corpus_tools.facemap"])
    assert meta["pattern"] == "full" and meta["n_vertices"] == mesh.n_vertices
    assert meta["mesh_sha256"] == facemap.file_sha256(OBJ)
    assert table.num_rows == 150 * mesh.n_vertices
    d = np.column_stack([table.column(c).to_numpy() for c in ("dx", "dy", "dz")])
    d = d.reshape(150, mesh.n_vertices, 3)
    # against an independent evaluation of the formula from the inputs
    motion = pos.astype(np.float32).astype(np.float64) - layout.template(names)[None]
    motion[~valid] = np.nan
    expected = facemap.map_motion(full, motion[:, [names.index(n) for n in full.markers]])
    np.testing.assert_allclose(d, expected, atol=facemap.QUANTUM_MM / 2 + 1e-5)
    assert np.isfinite(d).all()
    # the glb reproduces the Parquet within the reported bound and lasts as long as the clip
    for item, n in (("a01", 150), ("a02", 90)):
        rec = next(r for r in records if r["utterance_id"].endswith(item))
        clip = gltf.load_glb_clip(face / f"{item}.glb")
        assert clip.duration_s == pytest.approx(n * PERIOD_S, abs=1e-6)
        shown = gltf.reconstruct_mm(clip.targets_m, clip.key_weights[:n])
        tab = pq.read_table(face / f"{item}.parquet")
        d = np.column_stack([tab.column(c).to_numpy() for c in ("dx", "dy", "dz")])
        err = np.linalg.norm(shown - d.reshape(n, -1, 3), axis=2)
        assert err.max() <= rec["face_recon_max_mm"] + 1e-5
        assert rec["face_vertices_without_marker"] == 0
        assert rec["face_recon_max_mm"] <= rec["face_recon_bound_mm"] == 0.1
    # same inputs, same bytes
    first = {p.name: p.read_bytes() for p in face.iterdir()}
    assert main(args) == 0
    assert {p.name: p.read_bytes() for p in face.iterdir()} == first


def test_cli_with_a_user_mesh_and_placement(tmp_path, layout):
    """A speaker's own OBJ (quads, its own openings) and placement work end to end."""
    # a 60 x 40 mm patch around the mouth, 5 mm quads, the mouth a 2-cell-high slot
    nx, ny, step = 13, 9, 5.0
    slot = {(i, j) for i in range(3, 9) for j in (3, 4)}
    x0, y0 = -30.0, -86.0
    lines = ["# user mesh: quads", "o patch"]
    for j in range(ny):
        for i in range(nx):
            lines.append(f"v {x0 + i * step} {y0 + j * step} 40.0")
    for j in range(ny - 1):
        for i in range(nx - 1):
            if (i, j) in slot:
                continue
            a = j * nx + i + 1
            lines.append(f"f {a} {a + 1} {a + nx + 1} {a + nx}")
    obj = tmp_path / "patch.obj"
    obj.write_text("\n".join(lines) + "\n", encoding="utf-8")
    user_mesh = facemesh.read_obj(obj)
    assert len(facemesh.boundary_loops(user_mesh.triangles)) == 2
    # its own placement: lips moved onto the patch's slot rims (y = -71 lower, -61 upper)
    names = [
        "lip_upper_mid",
        "lip_upper_l_2",
        "lip_upper_r_2",
        "lip_lower_mid",
        "lip_lower_l_2",
        "lip_lower_r_2",
        "jaw_l_1",
        "jaw_r_1",
        "lip_philtrum",
    ]
    xy = {
        "lip_upper_mid": (0, -59),
        "lip_upper_l_2": (10, -59),
        "lip_upper_r_2": (-10, -59),
        "lip_lower_mid": (0, -73),
        "lip_lower_l_2": (10, -73),
        "lip_lower_r_2": (-10, -73),
        "jaw_l_1": (8, -82),
        "jaw_r_1": (-8, -82),
        "lip_philtrum": (0, -52),
    }
    tsv = tmp_path / "patch_placement.tsv"
    tsv.write_text(
        "marker\tx_mm\ty_mm\tz_mm\n"
        + "".join(f"{n}\t{xy[n][0]}\t{xy[n][1]}\t40\n" for n in names),
        encoding="utf-8",
    )
    placement = facemesh.read_placement(tsv)
    a = facemap.assignment_for_pattern(user_mesh, placement, layout, "full")
    # a vertex on the lower rim of the slot, right under an upper-lip marker
    v = user_mesh.vertices_mm
    lower_rim = int(np.flatnonzero((v[:, 0] == 0.0) & (v[:, 1] == -71.0))[0])
    assert naive_neighbours(user_mesh, placement, a.markers, lower_rim)[0].startswith(
        "lip_lower"
    )
    assert not any(n.startswith("lip_upper") for n, _ in a.neighbours(lower_rim))
    # markers: the placed ones move, lower lip down 5 mm, upper up 1 mm
    t = np.arange(60) * PERIOD_S
    rest = np.array([[*xy[n], 40.0] for n in names])
    pos = np.repeat(rest[None], 60, axis=0)
    ramp = np.linspace(0, 1, 60)
    for k, n in enumerate(names):
        pos[:, k, 1] += (-5.0 if n.startswith(("lip_lower", "jaw")) else 1.0) * ramp
    marker_file = tmp_path / "w001.parquet"
    write_markers(marker_file, "SPK-full-w001", layout, names, t, pos)
    face, summary = tmp_path / "face", tmp_path / "s.json"
    args = [
        "facemap", "--mesh", str(obj), "--placement", str(tsv), "--layout", str(LAYOUT),
        "--pattern", "full", "--face-dir", str(face), "--summary", str(summary),
        str(marker_file),
    ]  # fmt: skip
    assert main(args) == 0
    tab = pq.read_table(face / "w001.parquet")
    d = np.column_stack([tab.column(c).to_numpy() for c in ("dx", "dy", "dz")])
    d = d.reshape(60, user_mesh.n_vertices, 3)
    # the lower rim vertex ends 5 mm down (all its markers are lower lip / jaw)
    assert d[-1, lower_rim, 1] == pytest.approx(-5.0, abs=1e-5)
    upper_rim = int(np.flatnonzero((v[:, 0] == 0.0) & (v[:, 1] == -61.0))[0])
    assert d[-1, upper_rim, 1] == pytest.approx(1.0, abs=1e-5)
    rec = json.loads(summary.read_text())[0]
    clip = gltf.load_glb_clip(face / "w001.glb")
    assert clip.rest_m.shape == (user_mesh.n_vertices, 3)
    np.testing.assert_allclose(clip.rest_m * 1000, user_mesh.vertices_mm, atol=1e-3)
    shown = gltf.reconstruct_mm(clip.targets_m, clip.key_weights[:60])
    finite = np.isfinite(d).all(axis=2)
    err = np.linalg.norm(shown - np.nan_to_num(d), axis=2)[finite]
    assert err.max() <= rec["face_recon_max_mm"] + 1e-5
    # vertices farther than 35 mm from every placed marker have no motion and are counted
    assert rec["face_vertices_without_marker"] == a.unmapped.size
    assert np.isnan(d[:, a.unmapped]).all()


def test_cli_worker_pool_writes_the_same_bytes(tmp_path, layout):
    """``--jobs 2`` and ``3`` map the utterances in this process and one or two
    spawned workers: same files, same summary (in the order of the inputs) as one
    process."""
    names = layout.for_pattern("full").names
    marker_dir = tmp_path / "markers"
    marker_dir.mkdir()
    paths = []
    for i, n_frames in enumerate((70, 40, 55, 30, 45)):
        t, pos = synthetic_motion(layout, names, n_frames, seed=20 + i, noise_mm=0.05)
        paths.append(marker_dir / f"b0{i + 1}.parquet")
        write_markers(paths[-1], f"SPK-full-b0{i + 1}", layout, names, t, pos)
    outputs = {}
    for jobs in (1, 2, 3):
        face, summary = tmp_path / f"face{jobs}", tmp_path / f"s{jobs}.json"
        args = [
            "facemap", "--mesh", str(OBJ), "--placement", str(PLACEMENT),
            "--layout", str(LAYOUT), "--pattern", "full", "--face-dir", str(face),
            "--summary", str(summary), "--jobs", str(jobs), *map(str, paths),
        ]  # fmt: skip
        assert main(args) == 0
        outputs[jobs] = {p.name: p.read_bytes() for p in face.iterdir()}
        outputs[jobs]["summary"] = summary.read_bytes()
    assert len(outputs[1]) == 11
    assert outputs[2] == outputs[1]
    assert outputs[3] == outputs[1]
    records = json.loads(outputs[2]["summary"])
    assert [r["utterance_id"] for r in records] == [f"SPK-full-b0{i}" for i in range(1, 6)]


def test_cli_refuses_bad_requests(tmp_path, capsys, layout):
    base = ["facemap", "--mesh", str(OBJ), "--placement", str(PLACEMENT),
            "--layout", str(LAYOUT)]  # fmt: skip
    assert main([*base, "--pattern", "forehead", "--figure", str(tmp_path / "f.png")]) == 2
    assert "forehead" in capsys.readouterr().err
    assert main([*base, "--pattern", "full", str(tmp_path / "x.parquet")]) == 2
    assert "--face-dir" in capsys.readouterr().err
    args = [*base, "--pattern", "full", "--face-dir", str(tmp_path), "--summary",
            str(tmp_path / "s.json"), str(tmp_path / "missing.parquet")]  # fmt: skip
    assert main(args) == 2
    assert "missing.parquet: markers file not found" in capsys.readouterr().err
    assert not (tmp_path / "s.json").exists()
    # with workers: a refusal in one reaches the user the same way
    names = layout.for_pattern("full").names
    t, pos = synthetic_motion(layout, names, 20, seed=30)
    write_markers(tmp_path / "a01.parquet", "SPK-full-a01", layout, names, t, pos)
    pooled = [*args[:-1], "--jobs", "2", str(tmp_path / "a01.parquet"), args[-1]]
    assert main(pooled) == 2
    assert "missing.parquet: markers file not found" in capsys.readouterr().err
    assert not (tmp_path / "s.json").exists()
    assert main([*args[:-1], "--jobs", "0", args[-1]]) == 2
    assert "--jobs must be at least 1" in capsys.readouterr().err
