"""Rebuild the viewer's JavaScript bundle from the npm packages pinned in the repo.

The viewer page (``corpus-tools view``) embeds one minified file,
``corpus_tools/viewer/assets/three-gltf.min.js``: three.js and its GLTFLoader, at the
versions ``tools/viewer_bundle/package-lock.json`` pins, bundled by esbuild (also pinned
there) from ``tools/viewer_bundle/entry.js``. The file is committed so that neither a
user nor the workflow needs node; this script is how it was made:

    python tools/build_viewer_bundle.py            # npm ci, esbuild, write the bundle
    python tools/build_viewer_bundle.py --out DIR  # write elsewhere (the test compares)

It writes ``bundle.json`` beside the bundle: the bundle's SHA-256 and, for every package
in the bundle, the version and integrity the lock file records, which
``tests/viewer/test_bundle.py`` checks against the lock and the committed bytes.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = ROOT / "tools" / "viewer_bundle"
ASSETS = ROOT / "corpus_tools" / "viewer" / "assets"
BUNDLE_NAME = "three-gltf.min.js"
BUNDLED_PACKAGES = ("three", "esbuild")
ESBUILD_ARGS = (
    "--bundle",
    "--minify",
    "--format=iife",
    "--target=es2020",
    "--legal-comments=eof",
    "--charset=utf8",
)


def lock_entries(lock_path: Path | None = None) -> dict[str, dict]:
    """Version and integrity of each bundled package, as the lock file pins them."""
    lock_path = lock_path or PACKAGE_DIR / "package-lock.json"
    lock = json.loads(lock_path.read_text("utf-8"))
    out = {}
    for name in BUNDLED_PACKAGES:
        entry = lock["packages"][f"node_modules/{name}"]
        out[name] = {"version": entry["version"], "integrity": entry["integrity"]}
    return out


def build(out_dir: Path, *, install: bool = True) -> Path:
    """``npm ci`` (when ``install``) then esbuild; returns the bundle's path."""
    npm = shutil.which("npm")
    if npm is None:
        raise SystemExit("npm not found: install node (Debian: apt-get install npm)")
    if install or not (PACKAGE_DIR / "node_modules").is_dir():
        subprocess.run(
            [npm, "ci", "--no-audit", "--no-fund", "--ignore-scripts"],
            cwd=PACKAGE_DIR,
            check=True,
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    bundle = out_dir / BUNDLE_NAME
    esbuild = PACKAGE_DIR / "node_modules" / ".bin" / "esbuild"
    subprocess.run(
        [
            str(esbuild),
            "entry.js",
            *ESBUILD_ARGS,
            f"--outfile={bundle}",
            "--log-level=warning",
        ],
        cwd=PACKAGE_DIR,
        check=True,
    )
    record = {
        "bundle": BUNDLE_NAME,
        "sha256": hashlib.sha256(bundle.read_bytes()).hexdigest(),
        "packages": lock_entries(),
        "entry": "tools/viewer_bundle/entry.js",
        "esbuild_args": list(ESBUILD_ARGS),
    }
    (out_dir / "bundle.json").write_text(
        json.dumps(record, indent=2, sort_keys=True) + "\n"
    )
    return bundle


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ASSETS, help="output directory")
    parser.add_argument(
        "--no-install", action="store_true", help="reuse tools/viewer_bundle/node_modules"
    )
    args = parser.parse_args()
    bundle = build(args.out, install=not args.no_install)
    print(f"{bundle} ({bundle.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
