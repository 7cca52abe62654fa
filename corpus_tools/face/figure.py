"""The assignment figure: which markers move which vertices, for one pattern.

A reader of the report should see at a glance that the mapping respects the openings
(no line from a lower-lip vertex to an upper-lip marker, none across an eye) and where
the half pattern leaves the face without markers. The figure shows the mesh on its
frontal plane (wireframe grey, boundary edges black), the candidate markers (coloured by
region) and the markers the pattern lacks (hollow grey), a line from every vertex to each
of its markers (in the marker's colour, more opaque for a larger weight), and the vertices
with no admissible marker (red crosses).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure

from corpus_tools.atomic import atomic_path
from corpus_tools.face.facemap import Assignment
from corpus_tools.face.mesh import FaceMesh, Placement, boundary_edges, mesh_edges
from corpus_tools.session.layout import Layout

_REGION_COLOURS = {
    "forehead": "#7f7f7f",
    "eyebrow": "#8c564b",
    "eye": "#1f77b4",
    "nose": "#9467bd",
    "lip": "#d62728",
    "cheek": "#2ca02c",
    "contour": "#ff7f0e",
    "jaw": "#e377c2",
    "neck": "#17becf",
}


def assignment_figure(
    mesh: FaceMesh,
    placement: Placement,
    assignment: Assignment,
    layout: Layout,
    path: str | Path,
    *,
    title: str = "",
) -> None:
    """Draw the assignment of ``mesh`` and write it as PNG (atomically, no timestamps)."""
    v = mesh.vertices_mm[:, :2]
    # a bare Figure renders with Agg and touches no global pyplot state
    fig = Figure(figsize=(7.5, 9.0), dpi=110)
    ax = fig.add_subplot()
    edges, _ = mesh_edges(mesh.triangles)
    ax.add_collection(LineCollection(v[edges], colors="0.85", linewidths=0.35, zorder=1))
    ax.add_collection(
        LineCollection(
            v[boundary_edges(mesh.triangles)], colors="k", linewidths=1.4, zorder=3
        )
    )
    w = assignment.weights.tocoo()
    mk = np.array([placement.position(n)[:2] for n in assignment.markers])
    region = layout.region_of()
    if w.nnz:
        segs = np.stack([v[w.row], mk[w.col]], axis=1)
        rgb = np.array(
            [
                to_rgb(_REGION_COLOURS.get(region.get(assignment.markers[c], ""), "k"))
                for c in w.col
            ]
        )
        alpha = 0.2 + 0.7 * np.clip(w.data, 0.0, 1.0)
        ax.add_collection(
            LineCollection(
                list(segs), colors=np.column_stack([rgb, alpha]), linewidths=0.7, zorder=2
            )
        )
    chosen = set(assignment.markers)
    absent = [n for n in placement.markers if n not in chosen]
    if absent:
        p = np.array([placement.position(n)[:2] for n in absent])
        ax.scatter(
            p[:, 0],
            p[:, 1],
            s=22,
            facecolors="none",
            edgecolors="0.55",
            linewidths=0.8,
            zorder=4,
            label="not in pattern",
        )
    for reg, colour in _REGION_COLOURS.items():
        names = [n for n in assignment.markers if region.get(n) == reg]
        if names:
            p = np.array([placement.position(n)[:2] for n in names])
            ax.scatter(p[:, 0], p[:, 1], s=18, color=colour, zorder=5, label=reg)
    lost = assignment.unmapped
    if lost.size:
        ax.scatter(
            v[lost, 0],
            v[lost, 1],
            marker="x",
            s=16,
            color="red",
            linewidths=0.9,
            zorder=6,
            label=f"no marker ({lost.size})",
        )
    ax.set_aspect("equal")
    pad = 5.0
    ax.set_xlim(v[:, 0].min() - pad, v[:, 0].max() + pad)
    ax.set_ylim(v[:, 1].min() - pad, v[:, 1].max() + pad)
    ax.set_xlabel("x (mm, speaker's left →)")
    ax.set_ylabel("y (mm, up)")
    ax.set_title(
        title
        or f"{mesh.name}: {mesh.n_vertices} vertices, {mesh.n_triangles} triangles, "
        f"{len(assignment.markers)} markers",
        fontsize=9,
    )
    ax.legend(loc="lower left", fontsize=7, ncol=2, framealpha=0.85)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
