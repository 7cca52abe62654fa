"""``corpus-tools verify RELEASE_DIR``: check a release against its manifests.

Exit status: 0 when every payload file, Payload-Oxum and the tagmanifest agree; 1 when
something is missing, extra or changed (the summary names the files, grouped by
subtree); 2 when the directory is not a release.
"""

from __future__ import annotations

import argparse

from corpus_tools.release.bag import verify_release


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``verify`` sub-command."""
    p = subparsers.add_parser(
        "verify",
        help="check every file of a release against its manifest",
        description=(
            "Re-hash every payload file of a release and compare with manifest-sha256.txt; "
            "check bag-info Payload-Oxum, the corpus root hash and tagmanifest-sha256.txt."
        ),
    )
    p.add_argument(
        "release_dir", metavar="RELEASE_DIR", help="<corpus_root>/<name>-<version>"
    )
    p.add_argument("--max-paths", type=int, default=20, help="paths listed per subtree")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Verify and print the report."""
    report = verify_release(args.release_dir)
    print(report.summary(max_paths=args.max_paths))
    return 0 if report.ok else 1
