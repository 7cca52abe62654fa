"""Open a release and read one utterance's markers with the loader (issue #16 target).

Each measurement runs in a fresh Python process (nothing cached in the interpreter), a
few times, and prints the medians:

* ``import``: ``import corpus_tools.dataset`` alone;
* ``open+markers``: ``open_release(DIR)`` then ``release[uid].markers()`` after the
  import (the target: under 0.2 s), and the same with the imports of pyarrow.parquet
  included (what a fresh script pays in all);
* baseline, in the same run: ``pyarrow.parquet.ParquetFile(...).read()`` of the same
  markers file (the floor the loader adds its checks and reshaping to);
* with ``--against CHECKOUT``: ``open+markers`` of that checkout too (its ``.venv``,
  its code), interleaved with this one's, and the ratio this / that (wall and the
  child's CPU time, which the load of a shared machine disturbs less).

    python benchmarks/loader_speed.py [RELEASE_DIR] [--utterance ID] [--repeat 7]
        [--against CHECKOUT]

The default release is ``corpus/<name>-<version>`` from ``config/config.yaml``. The
machine is shared: the load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
c0 = time.process_time()
mode, release_dir, uid = sys.argv[1:4]
if mode == "loader":
    import corpus_tools.dataset as ds
    import pyarrow.parquet  # noqa: F401  (imported by the first read anyway)
    t1 = time.perf_counter()
    c1 = time.process_time()
    m = ds.open_release(release_dir)[uid].markers()
    t2 = time.perf_counter()
    c2 = time.process_time()
    shape = list(m.points_mm.shape)
elif mode == "import":
    import corpus_tools.dataset  # noqa: F401
    t1 = t2 = time.perf_counter()
    c1 = c2 = time.process_time()
    shape = []
else:
    import pyarrow.parquet as pq
    t1 = time.perf_counter()
    c1 = time.process_time()
    t = pq.ParquetFile(sys.argv[4]).read()
    t2 = time.perf_counter()
    c2 = time.process_time()
    shape = [t.num_rows]
print(json.dumps({"import_s": t1 - t0, "work_s": t2 - t1, "work_cpu_s": c2 - c1,
                  "shape": shape}))
"""


def run(mode: str, release: Path, uid: str, markers: Path, root: Path = ROOT) -> dict:
    python = sys.executable if root == ROOT else str(root / ".venv" / "bin" / "python")
    out = subprocess.run(
        [python, "-c", CHILD, mode, str(release), uid, str(markers)],
        capture_output=True,
        text=True,
        check=True,
        cwd=root,
        env=dict(os.environ, PYTHONPATH=str(root)),
    )
    return json.loads(out.stdout)


def main() -> None:
    import yaml

    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    default = ROOT / "corpus" / f"{cfg['corpus']['name']}-{cfg['corpus']['version']}"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("release", nargs="?", type=Path, default=default)
    parser.add_argument("--utterance", default=None, help="default: the first in the index")
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument(
        "--against", type=Path, default=None, help="a checkout to compare (its .venv)"
    )
    args = parser.parse_args()

    from corpus_tools.dataset import open_release

    release = open_release(args.release)
    if args.utterance:
        utt = release[args.utterance]
    else:  # the first with markers (the forehead pattern has none)
        utt = next(u for u in release if u.record.get("markers_path"))
    markers = utt.path("markers")
    print(
        f"release {args.release} ({len(release)} utterances), utterance {utt.utterance_id}"
    )
    print(f"load average {os.getloadavg()[0]:.2f} (2 cores, shared)")
    figures: dict[str, list[dict]] = {"import": [], "loader": [], "baseline": []}
    if args.against:
        figures["against"] = []
    for r in range(args.repeat):
        modes = list(figures) if r % 2 == 0 else list(figures)[::-1]
        for mode in modes:
            root = args.against.resolve() if mode == "against" else ROOT
            kind = "loader" if mode == "against" else mode
            figures[mode].append(run(kind, args.release, utt.utterance_id, markers, root))

    def med(mode: str, key: str) -> float:
        return statistics.median(r[key] for r in figures[mode])

    open_read = med("loader", "work_s")
    base = med("baseline", "work_s")
    print(f"import corpus_tools.dataset      {med('import', 'import_s'):.3f} s (median)")
    print(f"  + pyarrow.parquet               {med('loader', 'import_s'):.3f} s")
    print(
        f"open + markers {figures['loader'][0]['shape']}  {open_read:.3f} s "
        f"(target < 0.2 s: {'met' if open_read < 0.2 else 'MISSED'})"
    )
    print(
        f"  with the imports                {open_read + med('loader', 'import_s'):.3f} s"
    )
    ratio = open_read / base
    print(f"baseline ParquetFile.read        {base:.3f} s (loader / baseline {ratio:.1f}x)")
    if args.against:
        that = med("against", "work_s")
        cpu, that_cpu = med("loader", "work_cpu_s"), med("against", "work_cpu_s")
        print(
            f"open + markers in {args.against}: {that:.3f} s wall, {that_cpu:.3f} s CPU; "
            f"this checkout {open_read:.3f} s, {cpu:.3f} s CPU "
            f"(this / that: wall {open_read / that:.2f}x, CPU {cpu / that_cpu:.2f}x)"
        )


if __name__ == "__main__":
    main()
