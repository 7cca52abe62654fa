"""The ``corpus-tools`` command: one sub-command per pipeline stage.

Each stage lives in ``corpus_tools/commands/<stage>.py`` and exposes
``add_parser(subparsers) -> argparse.ArgumentParser`` whose parser sets ``func`` (a
callable taking the parsed arguments and returning an exit code). Known bad input raises
:class:`~corpus_tools.errors.CorpusError`; it is printed as one line naming the file and
item, and the exit status is 2, never a traceback.

With the environment variable ``CORPUS_TOOLS_RUSAGE`` set to a file path, each command
appends one JSON line to that file when it ends: its arguments and its CPU time (user +
system, seconds) and peak RSS, its own and its waited-for children's (worker processes,
ffmpeg) from ``getrusage``. Benchmarks use it for exact CPU per stage
(``benchmarks/full_session.py``); Snakemake's benchmark files sample the process tree
and miss short-lived children.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import resource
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
    finally:
        _record_rusage(argv)


def _record_rusage(argv: Sequence[str]) -> None:
    """Append this command's CPU time and peak RSS to ``$CORPUS_TOOLS_RUSAGE`` (if set)."""
    path = os.environ.get("CORPUS_TOOLS_RUSAGE")
    if not path:
        return
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    line = json.dumps(
        {
            "argv": list(argv),
            "pid": os.getpid(),
            "cpu_s": round(own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime, 3),
            "own_cpu_s": round(own.ru_utime + own.ru_stime, 3),
            "maxrss_mb": round(max(own.ru_maxrss, kids.ru_maxrss) / 1024, 1),
        }
    )
    try:
        # one write() of one line in append mode: concurrent jobs do not interleave
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, (line + "\n").encode())
        finally:
            os.close(fd)
    except OSError:
        pass  # a measurement aid: never fail the command for it


if __name__ == "__main__":
    sys.exit(main())
