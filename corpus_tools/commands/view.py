"""``corpus-tools view RELEASE_DIR --out DIR``: write the viewer pages of a release.

One offline HTML page per speaker and pattern (``DIR/<speaker>-<pattern>.html``, with
its media embedded, or for a large pattern in ``DIR/<speaker>-<pattern>_files/``; see
:mod:`corpus_tools.viewer.page`): pick an utterance and see its MP4 with the corpus
audio, the face mesh animating from its ``.glb`` and the head-frame marker
trajectories on one time cursor. Open a page in any browser, offline.
"""

from __future__ import annotations

import argparse
import sys

from corpus_tools.viewer import EMBED_MAX_MB


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``view`` sub-command."""
    p = subparsers.add_parser(
        "view",
        help="write one offline HTML viewer page per speaker and pattern of a release",
        description=(
            "Write DIR/<speaker>-<pattern>.html for a release: video with sound, the face "
            "clip and the marker trajectories on one time cursor, offline."
        ),
    )
    p.add_argument(
        "release_dir", metavar="RELEASE_DIR", help="<corpus_root>/<name>-<version>"
    )
    p.add_argument("--out", required=True, help="directory for the pages")
    p.add_argument("--speaker", action="append", help="only these speakers (glob; repeat)")
    p.add_argument("--pattern", action="append", help="only these patterns (glob; repeat)")
    p.add_argument("--item", action="append", help="only these items (glob; repeat)")
    p.add_argument(
        "--embed-max-mb",
        type=float,
        default=EMBED_MAX_MB,
        help="largest page, in MB of media, that embeds them (default %(default)s); "
        "a larger one links its media in <speaker>-<pattern>_files/ beside it; "
        "0: always link",
    )
    p.add_argument(
        "--reuse-dir",
        help="keep a linked page's media here and link them back on the next run for "
        "the utterances whose release files are unchanged (a cache; the workflow's "
        "results/reuse/viewer)",
    )
    p.add_argument("--verify", action="store_true", help="re-hash the release first")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Open the release and write the pages."""
    from corpus_tools.dataset import open_release
    from corpus_tools.viewer.page import write_pages

    release = open_release(args.release_dir, verify=args.verify)
    skipped: list[str] = []
    pages = write_pages(
        release,
        args.out,
        speaker=args.speaker,
        pattern=args.pattern,
        item=args.item,
        skipped=skipped,
        embed_max_mb=args.embed_max_mb,
        reuse_dir=args.reuse_dir,
    )
    for path in pages:
        print(path)
    if skipped:
        print(
            f"left out {len(skipped)} utterance(s) without markers or face clip "
            f"(e.g. {skipped[0]}: the forehead pattern has none)",
            file=sys.stderr,
        )
    return 0
