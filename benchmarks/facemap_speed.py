"""Benchmark the facemap stage: one take job, split into its steps.

Two passes over the same utterances:

1. in process, each step of :func:`corpus_tools.face.facemap.facemap_utterance` timed on
   its own (reading the markers, mapping the motion, the tidy table, the Parquet write,
   the gap fill, the PCA, the ``.glb``), median and total CPU ms per utterance;
2. the whole job as ``corpus-tools facemap`` in a child process (one BLAS thread, as
   Snakemake runs a ``threads: 1`` rule), with its wall time, CPU time and peak RSS;
   with ``--baseline-src DIR`` (a checkout of another commit, e.g. ``git archive``
   unpacked) the same job is run a second time on that tree's code, and the ratio
   printed.

The PCA step uses the stage's defaults (0.1 mm, up to 512 components), and beside it
the baseline of the same run: a K-by-K search of the rank (every K from the RMS bound
on, its residual formed by rank-1 updates and its maximum checked), which must choose
the same K (the count of agreeing utterances is printed).

The utterances are either markers Parquet files given on the command line (e.g. one take
of a built full-size session: ``results/takes/<speaker>/<pattern>/<take>/markers/*.parquet``
with that session's ``reference.json``), or ``--synthetic N`` generated ones (137-marker
``full`` pattern, ~3.5 s each, 0.2 mm noise, a few gaps; rest = the placement).

Usage::

    python benchmarks/facemap_speed.py --synthetic 40
    python benchmarks/facemap_speed.py --reference WF/results/FULL/full/reference.json \\
        WF/results/takes/FULL/full/full_t1/markers/c{09..50}.parquet ...
    python benchmarks/facemap_speed.py --jobs 2 ...   # the child also with --jobs 2
    python benchmarks/facemap_speed.py --baseline-src /tmp/main-src ...

Nothing is asserted: the figures are printed for a person to judge.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# one BLAS thread in this process and the child, as Snakemake sets for threads: 1
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

from corpus_tools.face import facemap, gltf  # noqa: E402
from corpus_tools.face import mesh as facemesh  # noqa: E402
from corpus_tools.products import read_markers  # noqa: E402
from corpus_tools.session.layout import read_layout  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MESH = REPO / "config" / "face" / "template.obj"
PLACEMENT = REPO / "config" / "face" / "template_placement.tsv"
LAYOUT = REPO / "config" / "layouts" / "atr137.tsv"
PERIOD_S = 1001 / 120000
MAX_ERROR_MM = 0.1  # config facemap.max_error_mm

_CHILD = (
    "import sys\n"
    "import corpus_tools\n"
    "from corpus_tools.cli import main\n"
    "print('child code', corpus_tools.__path__[0], file=sys.stderr)\n"
    "code = main()\n"
    "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
    "print('child peak RSS', int(hwm.split()[1]) // 1024, 'MB', file=sys.stderr)\n"
    "sys.exit(code)\n"
)


def synthetic_markers(out_dir: Path, n: int, seed: int = 0) -> list[Path]:
    """``n`` markers files as normalize writes them: the placement + smooth motion."""
    layout = read_layout(LAYOUT)
    placement = facemesh.read_placement(PLACEMENT)
    pattern = layout.for_pattern("full")
    names = list(pattern.names)
    regions = layout.region_of()
    rng = np.random.default_rng(seed)
    base = np.array(
        [placement.position(m) if m in placement.markers else np.zeros(3) for m in names]
    )
    paths = []
    for i in range(n):
        n_frames = int(rng.integers(330, 530))
        t = np.arange(n_frames) * PERIOD_S
        modes = rng.normal(0.0, 1.5, size=(6, len(names), 3))
        drive = np.stack(
            [np.sin(2 * np.pi * rng.uniform(0.5, 6) * t + rng.uniform(0, 6)) for _ in modes]
        )
        pos = base + np.einsum("kf,kmc->fmc", drive, modes)
        pos += rng.normal(0.0, 0.2, pos.shape)
        valid = np.ones((n_frames, len(names)), bool)
        for _ in range(3):  # a few gaps
            j, f0 = int(rng.integers(len(names))), int(rng.integers(n_frames - 40))
            valid[f0 : f0 + int(rng.integers(5, 40)), j] = False
        p = np.where(valid[:, :, None], pos, np.nan).astype(np.float32)
        item = f"x{i + 1:03d}"
        rows = n_frames * len(names)
        table = pa.table(
            {
                "utterance_id": pa.array([f"SYN-full-{item}"] * rows, pa.string()),
                "frame": pa.array(
                    np.repeat(np.arange(n_frames, dtype=np.int32), len(names))
                ),
                "time_s": pa.array(np.repeat(t, len(names))),
                "marker": pa.array(names * n_frames).dictionary_encode(),
                "region": pa.array(
                    [regions[m] for m in names] * n_frames
                ).dictionary_encode(),
                "x": pa.array(p[:, :, 0].ravel()),
                "y": pa.array(p[:, :, 1].ravel()),
                "z": pa.array(p[:, :, 2].ravel()),
                "filled": pa.array(np.zeros(rows, bool)),
                "valid": pa.array(valid.ravel()),
            }
        )
        path = out_dir / f"{item}.parquet"
        pq.write_table(table, path, compression="zstd")
        paths.append(path)
    return paths


def time_steps(paths: list[Path], reference: Path | None, out_dir: Path) -> None:
    """Pass 1: every step of one utterance on its own, CPU ms per utterance."""
    mesh = facemesh.read_obj(MESH)
    placement = facemesh.read_placement(PLACEMENT)
    layout = read_layout(LAYOUT)
    assignment = facemap.assignment_for_pattern(mesh, placement, layout, "full")
    if reference is not None:
        rest = facemap.read_rest_positions(reference, "full")
    else:
        rest = dict(zip(placement.markers, placement.positions_mm, strict=True))
    steps: dict[str, list[float]] = {}

    def clock(name: str, t0: float) -> float:
        t1 = time.process_time()
        steps.setdefault(name, []).append((t1 - t0) * 1e3)
        return t1

    n_frames = []
    same_k = 0
    for path in paths:
        t = time.process_time()
        frames = read_markers(path)
        t = clock("read markers", t)
        motion = facemap.map_motion(
            assignment, facemap.marker_motion(frames, rest, assignment.markers)
        )
        motion = np.round(motion / facemap.QUANTUM_MM) * facemap.QUANTUM_MM
        t = clock("map motion", t)
        table = facemap.vertex_motion_table(
            frames.utterance_id, frames.frames, frames.time_s, motion, {"bench": 1}
        )
        t = clock("tidy table", t)
        facemap.write_vertex_motion(table, out_dir / f"{path.stem}.parquet")
        t = clock("write parquet", t)
        filled = facemap.fill_for_playback(motion, frames.time_s)
        t = clock("fill gaps", t)
        clip = gltf.pca_morph_clip(filled, max_error_mm=MAX_ERROR_MM)
        t = clock("pca", t)
        same_k += k_by_k_rank(filled, MAX_ERROR_MM) == clip.n_components
        t = clock("pca K-by-K", t)
        data = gltf.glb_bytes(
            mesh.vertices_mm / gltf.MM_PER_M,
            mesh.triangles,
            clip,
            frames.time_s,
            period_s=PERIOD_S,
            name=frames.utterance_id,
            extras={"bench": 1},
        )
        gltf.write_glb(out_dir / f"{path.stem}.glb", data)
        clock("glb", t)
        n_frames.append(frames.frames.size)
    print(
        f"{len(paths)} utterances, {int(np.median(n_frames))} mocap frames (median), "
        f"{mesh.n_vertices} vertices"
    )
    print(f"{'step':16s} {'median CPU ms':>14s} {'total CPU s':>12s}")
    for name, ms in steps.items():
        print(f"{name:16s} {statistics.median(ms):14.2f} {sum(ms) / 1e3:12.2f}")
    stage = [v for k, v in steps.items() if k != "pca K-by-K"]
    total = [sum(v) for v in zip(*stage, strict=True)]
    print(f"{'all steps':16s} {statistics.median(total):14.2f} {sum(total) / 1e3:12.2f}")
    ratio = statistics.median(steps["pca K-by-K"]) / statistics.median(steps["pca"])
    print(
        f"pca vs K-by-K baseline: {ratio:.2f}x faster (medians), "
        f"same K {same_k}/{len(paths)}"
    )


def k_by_k_rank(displacements_mm: np.ndarray, max_error_mm: float) -> int:
    """The baseline: the rank a K-by-K search chooses (SVD and RMS bound as the module).

    From the first K the RMS bound lets through, the residual is updated by one rank-1
    product per K and its maximum Euclidean error compared with the bound.
    """
    f, v, _ = displacements_mm.shape
    x = displacements_mm.reshape(f, -1)
    xc = x - x.mean(axis=0)
    u, s, vt, removed = gltf._leading_svd(xc, 512)
    first = gltf._rms_first(xc, u, s, vt, removed, max_error_mm)
    residual = xc.copy()
    for i in range(s.size):
        residual -= np.outer(u[:, i] * s[i], vt[i])
        if (
            i >= first
            and gltf._euclidean_mm(residual.reshape(f, v, 3)).max() <= max_error_mm
        ):
            return i + 1
    return s.size


def time_job(
    paths: list[Path], reference: Path | None, out_dir: Path, jobs: int, src: Path = REPO
) -> float:
    """Pass 2: the take job as a child process on ``src``'s code: wall, CPU, peak RSS.

    Returns the job's CPU seconds.
    """
    cmd = [sys.executable, "-c", _CHILD, "facemap", "--mesh", str(MESH)]
    cmd += ["--placement", str(PLACEMENT), "--layout", str(LAYOUT), "--pattern", "full"]
    if reference is not None:
        cmd += ["--reference", str(reference.resolve())]
    cmd += ["--face-dir", str(out_dir), "--summary", str(out_dir / "summary.json")]
    if jobs != 1:
        cmd += ["--jobs", str(jobs)]
    cmd += [str(p.resolve()) for p in paths]
    env = dict(os.environ, PYTHONPATH=str(src), PYTHONDONTWRITEBYTECODE="1")
    before = os.times()
    t0 = time.perf_counter()
    # run in src: ``python -c`` puts the working directory first on sys.path
    done = subprocess.run(
        cmd, env=env, cwd=src, capture_output=True, text=True, check=False
    )
    wall = time.perf_counter() - t0
    after = os.times()
    if done.returncode != 0:
        sys.exit(f"job failed ({done.returncode}):\n{done.stderr[-2000:]}")
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    rss = [ln for ln in done.stderr.splitlines() if ln.startswith("child peak RSS")]
    if rss and jobs > 1:
        rss[-1] += " (the main process only; each worker holds about one utterance)"
    code = [ln[11:] for ln in done.stderr.splitlines() if ln.startswith("child code")]
    label = f", code in {code[0] if code else '?'}"
    print(
        f"job (--jobs {jobs}{label}): wall {wall:.2f} s, CPU {cpu:.2f} s, "
        f"{wall / len(paths) * 1e3:.1f} ms per utterance, {rss[-1] if rss else ''}"
    )
    return cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("markers", nargs="*", type=Path, help="markers Parquet files")
    parser.add_argument("--reference", type=Path, help="rest positions (reference JSON)")
    parser.add_argument("--synthetic", type=int, default=0, help="generate N utterances")
    parser.add_argument("--jobs", type=int, default=1, help="--jobs of the child job")
    parser.add_argument(
        "--baseline-src", type=Path, help="also run the job on this source tree's code"
    )
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}, BLAS threads 1")
    with tempfile.TemporaryDirectory(prefix="facemap-bench-") as tmp:
        tmp_dir = Path(tmp)
        paths = list(args.markers)
        if args.synthetic:
            (tmp_dir / "markers").mkdir()
            paths += synthetic_markers(tmp_dir / "markers", args.synthetic)
        if not paths:
            sys.exit("give markers files or --synthetic N")
        for sub in ("steps", "job", "baseline"):
            (tmp_dir / sub).mkdir()
        time_steps(paths, args.reference, tmp_dir / "steps")
        cpu = time_job(paths, args.reference, tmp_dir / "job", args.jobs)
        if args.baseline_src is not None:
            src = args.baseline_src.resolve()
            base = time_job(paths, args.reference, tmp_dir / "baseline", args.jobs, src)
            print(f"job CPU vs {src}: {base / cpu:.2f}x less")


if __name__ == "__main__":
    main()
