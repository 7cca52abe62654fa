"""``corpus-tools diff A B``: what changed between two releases or manifests, by subtree.

A and B may each be a release directory, a version-record directory
(``manifests/<name>-<version>/``) or a manifest file. Exit status: 0 when identical, 1 when
they differ (the summary is printed), 2 when an argument is not a manifest.
"""

from __future__ import annotations

import argparse

from corpus_tools.release.manifest import diff_manifests


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``diff`` sub-command."""
    p = subparsers.add_parser(
        "diff",
        help="compare two releases or manifests, by subtree",
        description=(
            "Compare the payload manifests of A and B (release dirs, manifests/<...> "
            "record dirs or manifest-sha256.txt files): files added, removed and changed."
        ),
    )
    p.add_argument("a", metavar="A", help="old release, record dir or manifest")
    p.add_argument("b", metavar="B", help="new release, record dir or manifest")
    p.add_argument("--max-paths", type=int, default=20, help="paths listed per subtree")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Diff and print the summary."""
    diff = diff_manifests(args.a, args.b)
    print(diff.summary(max_paths=args.max_paths))
    return 0 if diff.identical else 1
