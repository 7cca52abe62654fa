"""``corpus-tools tape-drift SYNC.json...``: one drift for the takes of a DAT tape.

Reads the per-take sync results of one tape (``corpus-tools sync --out``), fits the
tape's drift over all of them (:func:`corpus_tools.sync.fit_tape`) and writes it, with
every take checked on it, as JSON. A take whose own drift disagrees with the tape's
beyond its own uncertainty is flagged, left out of the tape's fit, and named on
standard error; the QC sync table shows the check.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from typing import Any

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.sync import SyncParams, SyncResult, fit_tape
from corpus_tools.textio import read_json

_DEFAULTS = SyncParams()


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``tape-drift`` sub-command."""
    p = subparsers.add_parser(
        "tape-drift",
        help="one clock drift over every take of a DAT tape; flag takes that disagree",
        description=(
            "Fit one drift to the window lags of every take of a DAT tape (an offset per "
            "take and lag-line segment), flag takes whose own drift disagrees with it "
            "beyond 3 of their standard errors, and write the fit as JSON."
        ),
    )
    p.add_argument("syncs", nargs="+", metavar="SYNC.json", help="the takes' sync results")
    p.add_argument("--out", help="write the JSON here (atomically) instead of stdout")
    p.add_argument(
        "--window-s",
        type=float,
        default=_DEFAULTS.window_s,
        help="the sync's window length (for the overlap of windows; %(default)s s)",
    )
    p.set_defaults(func=run)
    return p


def _load(path: str) -> SyncResult:
    doc = read_json(path, "sync")
    if not isinstance(doc, dict):
        raise CorpusError("a sync file must hold a JSON object", path=path)
    try:
        return SyncResult.from_json_dict(doc)
    except TypeError as exc:
        raise CorpusError(f"not a sync result: {exc}", path=path) from None


def run(args: argparse.Namespace) -> int:
    """Fit, report flagged takes, write."""
    results = [_load(p) for p in args.syncs]
    tapes = sorted({r.dat for r in results})
    if len(tapes) != 1:
        raise CorpusError(f"the sync results are of several tapes: {', '.join(tapes)}")
    fit = fit_tape(results, SyncParams(window_s=args.window_s))
    doc: dict[str, Any] = dataclasses.asdict(fit)
    doc["n_flagged"] = fit.n_flagged
    for t in fit.takes:
        if t.flagged:
            print(
                f"corpus-tools tape-drift: warning: tape {fit.dat}: take {t.take}'s drift "
                f"{t.drift_ppm:.3f} ppm (SE {t.drift_se_ppm:.3f}) lies "
                f"{t.disagreement_se:+.1f} SE from the tape's {fit.drift_ppm:.3f} ppm; "
                "left out of the tape's fit",
                file=sys.stderr,
            )
    text = json.dumps(doc, indent=1) + "\n"
    if args.out:
        write_text_atomic(args.out, text)
    else:
        sys.stdout.write(text)
    print(
        f"tape {fit.dat}: drift {fit.drift_ppm:.3f} ppm (SE {fit.drift_se_ppm:.3f}) over "
        f"{len(fit.takes)} take(s), {fit.n_flagged} flagged",
        file=sys.stderr,
    )
    return 0
