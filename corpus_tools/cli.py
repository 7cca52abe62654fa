"""The ``corpus-tools`` command: one sub-command per pipeline stage.

Each stage lives in ``corpus_tools/commands/<stage>.py`` and exposes
``add_parser(subparsers) -> argparse.ArgumentParser`` whose parser sets ``func`` (a
callable taking the parsed arguments and returning an exit code). Known bad input raises
:class:`~corpus_tools.errors.CorpusError`; it is printed as one line naming the file and
item, and the exit status is 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from corpus_tools import __version__
from corpus_tools.cpu import pin_blas_kernels
from corpus_tools.errors import CorpusError

pin_blas_kernels()  # before any command imports numpy: the same bits on any AVX2 CPU

COMMANDS = (
    "sample",
    "probe",
    "sync",
    "tape-drift",
    "plan",
    "propose-cuts",
    "review-cuts",
    "merge-cuts",
    "segment",
    "normalize",
    "facemap",
    "proxy",
    "reference",
    "qc-take",
    "qc",
    "release",
    "verify",
    "diff",
    "view",
)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Collect the sub-commands whose modules are present (or just ``only``).

    Importing one command module costs little, importing all of them about a second
    (numerics, plotting, the sample generator): a per-take job runs one command, so
    ``main`` builds the parser of that command alone.
    """
    parser = argparse.ArgumentParser(
        prog="corpus-tools",
        description="Build an audio-visual speech corpus from raw studio captures.",
    )
    parser.add_argument("--version", action="version", version=__version__)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS if only is None else (only,):
        module_name = f"corpus_tools.commands.{name.replace('-', '_')}"
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                continue
            raise
        module.add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv[0] if argv and argv[0] in COMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except CorpusError as exc:
        print(f"corpus-tools {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
