"""``corpus-tools release``: assemble the corpus as a versioned BagIt bag.

Exit status: 0 when the release was created, was already there unchanged, or (with
``--check-only``) matches the committed record; 1 when ``--check-only`` finds a difference
(the summary is printed); 2 on bad input or a refused build (cli.py prints the error).
"""

from __future__ import annotations

import argparse
import json

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.release.assemble import Mode, assemble_release
from corpus_tools.release.card import LAYOUT_COLUMNS
from corpus_tools.release.croissant import About
from corpus_tools.release.index import load_records, load_texts
from corpus_tools.textio import read_tsv


def _label_value(text: str) -> tuple[str, str]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected LABEL=VALUE, got {text!r}")
    label, value = text.split("=", 1)
    return label.strip(), value.strip()


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``release`` sub-command."""
    p = subparsers.add_parser(
        "release",
        help="assemble the release bag, utterances.parquet and the version record",
        description=(
            "Build <corpus-root>/<name>-<version>/ (a BagIt bag) from a staging tree laid "
            "out as the payload, and write manifests/<name>-<version>/. Refuses a build "
            "whose content differs from an existing record or release of that version."
        ),
    )
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--staging", help="staging tree (payload layout)")
    source.add_argument(
        "--take-dirs",
        nargs="+",
        metavar="DIR",
        help="take directories <speaker>/<pattern>/<take>/<kind>/ (the workflow's)",
    )
    p.add_argument(
        "--records", required=True, nargs="+", metavar="F.json",
        help="per-take JSON record files (lists of per-utterance objects)",
    )  # fmt: skip
    p.add_argument("--corpus-root", help="directory that holds releases")
    p.add_argument("--name", required=True, help="corpus name (config)")
    p.add_argument("--version", required=True, help="corpus semantic version (config)")
    p.add_argument("--manifests-dir", required=True, help="committed manifests/ directory")
    p.add_argument("--texts", help="optional prompt texts TSV: item_id<TAB>text")
    p.add_argument("--date", help="Bagging-Date YYYY-MM-DD (default: none, deterministic)")
    p.add_argument(
        "--bag-info", action="append", type=_label_value, default=[], metavar="LABEL=VALUE",
        help="extra bag-info.txt label (repeatable), e.g. Source-Organization=ATR",
    )  # fmt: skip
    p.add_argument(
        "--receipt", metavar="FILE.json",
        help="also write the result (status, root hash, counts) as JSON, e.g. for a rule",
    )  # fmt: skip
    p.add_argument(
        "--digest-cache", metavar="FILE.tsv",
        help="reuse the SHA-256 of files unchanged (inode, size, mtime) since the last "
        "run, kept in this file (default: hash every file)",
    )  # fmt: skip
    p.add_argument(
        "--digest-seeds", nargs="*", default=[], metavar="DIGESTS.tsv",
        help="digest tables the take jobs wrote (their reuse stores' digests.tsv): "
        "a file with the same inode, size and mtime is not hashed again; missing "
        "tables are ignored",
    )  # fmt: skip
    about = p.add_argument_group(
        "dataset card and croissant.json (config corpus:); without --describe neither "
        "is written"
    )
    about.add_argument(
        "--describe", action="store_true",
        help="write croissant.json and the card README.md beside the bag's tag files",
    )  # fmt: skip
    about.add_argument("--title", help="human-readable corpus name")
    about.add_argument("--description", default="", help="what the corpus is")
    about.add_argument("--license", default="", help="licence URL or SPDX identifier")
    about.add_argument("--citation", default="", help="how to cite the corpus")
    about.add_argument("--url", default="", help="home page of the corpus")
    about.add_argument("--creator", action="append", default=[], help="repeatable")
    about.add_argument(
        "--layout", action="append", default=[], type=_label_value,
        metavar="SPEAKER=LAYOUT.tsv", help="a speaker's marker layout, for the marker map",
    )  # fmt: skip
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--check-only", action="store_true",
        help="compare with the committed record; write nothing; exit 1 if it differs",
    )  # fmt: skip
    mode.add_argument(
        "--record-only", action="store_true",
        help="write the version record without building the release directory",
    )  # fmt: skip
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the release; print its summary."""
    mode: Mode = "check" if args.check_only else "record" if args.record_only else "release"
    if mode == "release" and not args.corpus_root:
        raise CorpusError("--corpus-root is required unless --check-only or --record-only")
    extra: dict[str, list[str]] = {}
    for label, value in args.bag_info:
        extra.setdefault(label, []).append(value)
    about = layouts = None
    if args.describe:
        about = About(
            title=args.title, description=args.description, license=args.license,
            citation=args.citation, url=args.url, creators=tuple(args.creator),
            date=args.date,
        )  # fmt: skip
        layouts = {
            speaker: [
                {c: row[c] for c in LAYOUT_COLUMNS}
                for row in read_tsv(path, LAYOUT_COLUMNS)
            ]
            for speaker, path in args.layout
        }
    result = assemble_release(
        args.staging,
        load_records(args.records),
        take_dirs=args.take_dirs or (),
        corpus_root=args.corpus_root,
        name=args.name,
        version=args.version,
        manifests_dir=args.manifests_dir,
        texts=load_texts(args.texts) if args.texts else None,
        bag_info_extra=extra,
        date=args.date,
        mode=mode,
        digest_cache=args.digest_cache,
        digest_seeds=args.digest_seeds,
        about=about,
        layouts=layouts,
    )
    print(result.summary())
    print(
        f"file digests: {result.digests_reused} known (take jobs' tables or the cache), "
        f"{result.digests_hashed} hashed here"
    )
    if args.receipt:
        text = json.dumps(result.to_dict(), indent=2, sort_keys=True) + "\n"
        write_text_atomic(args.receipt, text)
    return 1 if result.status == "differs" else 0
