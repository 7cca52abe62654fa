"""``corpus-tools facemap``: marker motion onto the face mesh, one take per call.

Examples
--------
Map the utterances of one take and write ``face/<item>.parquet`` + ``face/<item>.glb``::

    corpus-tools facemap --mesh config/face/template.obj \\
        --placement config/face/template_placement.tsv \\
        --layout config/layouts/atr137.tsv --pattern full \\
        --reference results/F01/full/reference.json \\
        --face-dir data/F01/full/face --summary records/t01.facemap.json \\
        data/F01/full/markers/a01.parquet data/F01/full/markers/a02.parquet

Only the assignment figure of a pattern (no marker files)::

    corpus-tools facemap --mesh … --placement … --layout … --pattern half --figure half.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "facemap",
        help="map normalized marker motion onto a face mesh (Parquet + glTF)",
        description=(
            "Map each utterance's normalized marker motion onto the face mesh by the "
            "paper's inverse-distance weighting of the 3 nearest markers not separated "
            "from the vertex by an opening, and write face/<item>.parquet (per-vertex "
            "motion, mm) and face/<item>.glb (glTF 2.0 morph-target animation)."
        ),
    )
    parser.add_argument(
        "markers", nargs="*", type=Path, help="markers Parquet, one per utterance"
    )
    parser.add_argument(
        "--mesh", type=Path, required=True, help="face mesh OBJ (mm, head frame)"
    )
    parser.add_argument(
        "--placement", type=Path, required=True, help="marker placement TSV"
    )
    parser.add_argument("--layout", type=Path, required=True, help="marker layout TSV")
    parser.add_argument("--pattern", required=True, help="marker pattern (full, half)")
    parser.add_argument(
        "--reference",
        type=Path,
        help="rest marker positions (reference JSON, Parquet or TSV); default: the "
        "placement (right only when the markers are in the template frame, as for "
        "synthetic data)",
    )
    parser.add_argument(
        "--face-dir", type=Path, help="directory for <item>.parquet and .glb"
    )
    parser.add_argument("--summary", type=Path, help="per-utterance records (JSON list)")
    parser.add_argument(
        "--figure", type=Path, help="also write the assignment figure (PNG)"
    )
    parser.add_argument(
        "--max-error-mm",
        type=float,
        default=0.1,
        help="PCA bound: keep the fewest components with max error <= this (default 0.1)",
    )
    parser.add_argument(
        "--max-components", type=int, default=16, help="cap on PCA components (default 16)"
    )
    parser.add_argument(
        "--max-distance-mm",
        type=float,
        default=35.0,
        help="markers farther than this from a vertex are not candidates; 0 for no limit "
        "(default 35)",
    )
    parser.add_argument(
        "--neighbours",
        type=int,
        default=3,
        help="markers per vertex (default 3, the paper's)",
    )
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from corpus_tools import facemap, facemesh
    from corpus_tools.layout import read_layout

    if args.markers and (args.face_dir is None or args.summary is None):
        raise CorpusError("--face-dir and --summary are required with marker files")
    if not args.markers and args.figure is None:
        raise CorpusError("nothing to do: give marker files or --figure")
    if args.max_error_mm <= 0:
        raise CorpusError(f"--max-error-mm must be positive, got {args.max_error_mm}")
    if args.max_components < 1:
        raise CorpusError(f"--max-components must be at least 1, got {args.max_components}")
    stems = [p.stem for p in args.markers]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise CorpusError(f"two marker files would write the same face/{dup[0]}.* outputs")

    mesh = facemesh.read_obj(args.mesh)
    placement = facemesh.read_placement(args.placement)
    layout = read_layout(args.layout)
    max_distance = args.max_distance_mm if args.max_distance_mm > 0 else None
    try:
        assignment = facemap.assignment_for_pattern(
            mesh,
            placement,
            layout,
            args.pattern,
            n_neighbours=args.neighbours,
            max_distance_mm=max_distance,
        )
    except CorpusError as exc:
        raise CorpusError(exc.message, path=args.placement, item=exc.item) from None

    if args.figure is not None:
        from corpus_tools.facemap_figure import assignment_figure

        title = (
            f"{mesh.name}, pattern {args.pattern}: {mesh.n_vertices} vertices, "
            f"{mesh.n_triangles} triangles\n{len(assignment.markers)} markers, "
            f"{assignment.unmapped.size} vertices without marker"
        )
        assignment_figure(mesh, placement, assignment, layout, args.figure, title=title)

    if not args.markers:
        return 0
    if args.reference is not None:
        rest = facemap.read_rest_positions(args.reference, args.pattern)
    else:
        rest = dict(zip(placement.markers, placement.positions_mm, strict=True))
    provenance = {
        "mesh": args.mesh.name,
        "mesh_sha256": facemap.file_sha256(args.mesh),
        "placement": args.placement.name,
        "placement_sha256": facemap.file_sha256(args.placement),
        "layout": layout.name,
        "pattern": args.pattern,
        "n_neighbours": assignment.n_neighbours,
        "max_distance_mm": assignment.max_distance_mm,
        "rest": "reference" if args.reference is not None else "placement",
    }
    records = []
    for path in args.markers:
        frames = facemap.read_marker_frames(path)
        summary = facemap.facemap_utterance(
            frames,
            mesh,
            assignment,
            rest,
            args.face_dir / f"{path.stem}.parquet",
            args.face_dir / f"{path.stem}.glb",
            max_error_mm=args.max_error_mm,
            max_components=args.max_components,
            metadata=provenance,
        )
        records.append(summary.as_record())
        print(
            f"{summary.utterance_id}: K={summary.face_pca_components} "
            f"rms={summary.face_recon_rms_mm:.4f} mm "
            f"max={summary.face_recon_max_mm:.4f} mm",
            file=sys.stderr,
        )
    write_text_atomic(args.summary, json.dumps(records, indent=2, sort_keys=True) + "\n")
    return 0
