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

The same in two processes, this one and a spawned worker (same outputs, byte for
byte; about half the wall time when two cores are free, the same CPU time)::

    corpus-tools facemap … --jobs 2 data/F01/full/markers/*.parquet

The job uses one BLAS thread unless ``OPENBLAS_NUM_THREADS`` (or ``OMP_NUM_THREADS``)
says otherwise: the ``.glb`` bytes depend on the BLAS thread count, and one thread is
what Snakemake gives a ``threads: 1`` job.

Only the assignment figure of a pattern (no marker files)::

    corpus-tools facemap --mesh … --placement … --layout … --pattern half --figure half.png
"""

from __future__ import annotations

import argparse
import ctypes
import json
import multiprocessing
import os
import sys
from collections import deque
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.reuse import ReuseStore, file_identity, file_sha256, fingerprint
from corpus_tools.textio import record_items

if TYPE_CHECKING:  # the heavy modules are imported when the command runs
    import numpy as np

    from corpus_tools.face.facemap import Assignment, FaceSummary
    from corpus_tools.face.mesh import FaceMesh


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
        "--segment-records",
        type=Path,
        metavar="REC.json",
        help="the take's segment record: map <markers-dir>/<item>.parquet of its items",
    )
    parser.add_argument(
        "--markers-dir", type=Path, metavar="DIR", help="with --segment-records"
    )
    parser.add_argument(
        "--face-dir", type=Path, help="directory for <item>.parquet and .glb"
    )
    parser.add_argument(
        "--reuse-dir",
        type=Path,
        help="keep the face files here by fingerprint and reuse those of unchanged "
        "markers files (corpus_tools.reuse; default: map every utterance)",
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
        "--max-components",
        type=int,
        default=512,
        help="cap on PCA components (default 512; a clip at the cap may exceed the bound)",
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
    parser.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="utterances mapped in parallel by this many processes: this one and N-1 "
        "spawned workers (default 1; outputs are the same for any value)",
    )
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    _single_blas_thread()
    _retain_freed_memory()
    from corpus_tools.face import facemap
    from corpus_tools.face import mesh as facemesh
    from corpus_tools.session.layout import read_layout

    if (args.segment_records is None) != (args.markers_dir is None):
        raise CorpusError("--segment-records and --markers-dir go together")
    if args.segment_records is not None:
        args.markers = list(args.markers) + [
            args.markers_dir / f"{item}.parquet"
            for item in record_items(args.segment_records)
        ]
    if (args.markers or args.segment_records) and (
        args.face_dir is None or args.summary is None
    ):
        raise CorpusError("--face-dir and --summary are required with marker files")
    if not args.markers and args.segment_records is None and args.figure is None:
        raise CorpusError("nothing to do: give marker files or --figure")
    if args.max_error_mm <= 0:
        raise CorpusError(f"--max-error-mm must be positive, got {args.max_error_mm}")
    if args.max_components < 1:
        raise CorpusError(f"--max-components must be at least 1, got {args.max_components}")
    if args.jobs < 1:
        raise CorpusError(f"--jobs must be at least 1, got {args.jobs}")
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
        from corpus_tools.face.figure import assignment_figure

        title = (
            f"{mesh.name}, pattern {args.pattern}: {mesh.n_vertices} vertices, "
            f"{mesh.n_triangles} triangles\n{len(assignment.markers)} markers, "
            f"{assignment.unmapped.size} vertices without marker"
        )
        assignment_figure(mesh, placement, assignment, layout, args.figure, title=title)

    if not args.markers and args.segment_records is None:
        return 0
    args.face_dir.mkdir(parents=True, exist_ok=True)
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
    job = _Job(
        mesh,
        assignment,
        rest,
        args.face_dir,
        args.max_error_mm,
        args.max_components,
        provenance,
    )
    store = ReuseStore(args.reuse_dir)
    shared = [
        "facemap", provenance, args.max_error_mm, args.max_components,
        None if args.reference is None else file_sha256(args.reference),
        file_sha256(args.layout),
    ]  # fmt: skip
    kept: dict[Path, dict[str, object]] = {}
    keys: dict[Path, str] = {}
    for path in args.markers:
        keys[path] = fingerprint(*shared, path.stem, file_identity(path))
        record = store.fetch_record(keys[path], path.stem)
        if record is not None and store.fetch(keys[path], _face_files(job, path)):
            kept[path] = record
    todo = [p for p in args.markers if p not in kept]
    for path in kept:
        print(f"{kept[path]['utterance_id']}: unchanged, reused", file=sys.stderr)
    mapped: dict[Path, dict[str, object]] = {}
    for path, summary in zip(todo, _map_all(job, todo, args.jobs), strict=True):
        mapped[path] = summary.as_record()
        store.keep(keys[path], _face_files(job, path))
        store.keep_record(keys[path], path.stem, mapped[path])
        print(
            f"{summary.utterance_id}: K={summary.face_pca_components} "
            f"rms={summary.face_recon_rms_mm:.4f} mm "
            f"max={summary.face_recon_max_mm:.4f} mm"
            + ("" if summary.within_bound else f" ABOVE THE BOUND {args.max_error_mm} mm"),
            file=sys.stderr,
        )
    store.prune()
    records = [kept[p] if p in kept else mapped[p] for p in args.markers]
    write_text_atomic(args.summary, json.dumps(records, indent=2, sort_keys=True) + "\n")
    return 0


def _face_files(job: _Job, markers: Path) -> dict[str, Path]:
    """The face files one markers file maps to (kind -> path, for the reuse store)."""
    return {
        "face": job.face_dir / f"{markers.stem}.parquet",
        "face_glb": job.face_dir / f"{markers.stem}.glb",
    }


def _single_blas_thread() -> None:
    """Run the BLAS on one thread, whatever the environment says.

    Why: the PCA's eigen-decomposition rounds differently with another thread count, so
    the ``.glb`` bytes would depend on the machine's cores or on the job's ``threads``
    (Snakemake sets ``OMP_NUM_THREADS`` etc. to them: measured, 35 of 126 clips of a take
    differ with 2 threads, and the sample's ``w001.glb`` with ``threads: 2``), and two
    BLAS threads on two busy cores slow the job down. Parallelism comes from
    ``--jobs`` (spawned workers inherit the setting). Without effect once numpy is
    loaded, so it runs before the command imports it.
    """
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"


def _retain_freed_memory() -> None:
    """Let glibc keep freed heap memory for the next utterance instead of unmapping it.

    Why: one utterance allocates and frees some 50 MB of 1-6 MB arrays; by default
    glibc hands much of it back to the kernel, and the next utterance faults it in
    again (and has it zeroed); peak RSS stays about the same (the memory is reused,
    not added to; figures in ``benchmarks/README.md``). Allocations
    below 64 MB come from the heap, and up to 256 MB of free heap is kept. No effect
    (and no error) where the C library is not glibc.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return
    m_trim_threshold, m_mmap_threshold = -1, -3  # <malloc.h>
    mallopt(m_mmap_threshold, 64 << 20)
    mallopt(m_trim_threshold, 256 << 20)


@dataclass(frozen=True)
class _Job:
    """What every utterance of the job shares (computed once, sent once to a worker)."""

    mesh: FaceMesh
    assignment: Assignment
    rest_mm: dict[str, np.ndarray]
    face_dir: Path
    max_error_mm: float
    max_components: int
    provenance: dict[str, object]

    def map_one(self, path: Path) -> FaceSummary:
        from corpus_tools.face import facemap
        from corpus_tools.products import read_markers

        return facemap.facemap_utterance(
            read_markers(path),
            self.mesh,
            self.assignment,
            self.rest_mm,
            self.face_dir / f"{path.stem}.parquet",
            self.face_dir / f"{path.stem}.glb",
            max_error_mm=self.max_error_mm,
            max_components=self.max_components,
            metadata=self.provenance,
        )


def _map_all(job: _Job, paths: list[Path], n_jobs: int) -> Iterator[FaceSummary]:
    """The summaries in the order of ``paths``, mapped by ``n_jobs`` processes: this
    one and ``n_jobs - 1`` spawned workers.

    This process maps utterances too, so a job starts one worker fewer (each imports
    numpy, scipy and pyarrow anew). Workers are spawned (not forked: pyarrow's and
    BLAS's threads do not survive a fork safely), get the job once, and are kept one
    utterance ahead (one running, one queued) so that they do not wait while this
    process maps one. Utterances are handed out in order, to a worker when one has
    room, else mapped here; a summary is yielded once it and all before it are done.
    Each process holds about one utterance at a time.
    """
    n_jobs = min(n_jobs, len(paths))
    if n_jobs <= 1:
        for path in paths:
            yield job.map_one(path)
        return
    n_workers = n_jobs - 1
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        n_workers, mp_context=context, initializer=_init_worker, initargs=(job,)
    )
    pending = deque(range(len(paths)))  # not handed out yet
    futures: dict[int, Future[FaceSummary]] = {}
    done: dict[int, FaceSummary] = {}
    try:
        for i in range(len(paths)):
            while i not in done:
                busy = sum(not f.done() for f in futures.values())
                while pending and busy < 2 * n_workers:
                    j = pending.popleft()
                    futures[j] = pool.submit(_worker_map_one, paths[j])
                    busy += 1
                for j in [j for j, f in futures.items() if f.done()]:
                    done[j] = futures.pop(j).result()
                if i in done:
                    break
                if pending:
                    j = pending.popleft()
                    done[j] = job.map_one(paths[j])
                else:
                    done[i] = futures.pop(i).result()
            yield done.pop(i)
    finally:
        # on a failure, stop at once: utterances not started are not mapped
        pool.shutdown(wait=True, cancel_futures=True)


_WORKER_JOB: _Job | None = None


def _init_worker(job: _Job) -> None:
    global _WORKER_JOB
    _retain_freed_memory()
    _WORKER_JOB = job


def _worker_map_one(path: Path) -> FaceSummary:
    assert _WORKER_JOB is not None
    return _WORKER_JOB.map_one(path)
