"""``corpus-tools propose-cuts``: one take's cut list proposed from its recording.

Reads the take's row of ``takes.tsv``, its prompts in ``script.tsv``, its probe and
sync JSON, the DAT and the C3D, and writes ``cuts.proposed.tsv``
(:mod:`corpus_tools.propose.table`) and, with ``--figure``, the review figure. The
method is :func:`corpus_tools.propose.take.propose_take`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.propose.script import read_script
from corpus_tools.propose.table import write_proposed
from corpus_tools.propose.take import propose_take
from corpus_tools.session.cutlist import read_takes
from corpus_tools.session.inventory import read_inventory, read_texts
from corpus_tools.session.layout import PATTERNS, read_layout
from corpus_tools.textio import read_json

DEFAULT_PRE_ROLL_S = 0.15
DEFAULT_POST_ROLL_S = 0.2


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``propose-cuts`` sub-command."""
    p = subparsers.add_parser(
        "propose-cuts",
        help="propose a take's cuts from its DAT audio, lip markers and script",
        description=(
            "Detect the utterances of TAKE in its synced DAT audio, reject breaths, "
            "smacks, coughs and creaks, align the utterances to the take's prompts in "
            "<raw-dir>/script.tsv and write cuts.proposed.tsv (the cuts.tsv columns, "
            "then onset_s, offset_s, confidence, flags)."
        ),
    )
    p.add_argument("--take", required=True)
    p.add_argument("--pattern", required=True, choices=PATTERNS)
    p.add_argument("--raw-dir", required=True, help="the pattern's raw directory")
    p.add_argument("--script", help="the script (default <raw-dir>/script.tsv)")
    p.add_argument("--inventory", required=True, help="config/inventory.tsv")
    p.add_argument("--layout", required=True, help="the marker layout table")
    p.add_argument("--probe", required=True, help="the take's probe JSON")
    p.add_argument("--sync", required=True, help="the take's sync JSON")
    p.add_argument(
        "--texts",
        help="prompt texts (item_id, text): expected durations of the script rows "
        "without a text column value",
    )
    p.add_argument(
        "--pre-roll-s",
        type=float,
        default=DEFAULT_PRE_ROLL_S,
        help="seconds kept before the speech onset (%(default)s)",
    )
    p.add_argument(
        "--post-roll-s",
        type=float,
        default=DEFAULT_POST_ROLL_S,
        help="seconds kept after the speech offset (%(default)s)",
    )
    p.add_argument("--out", required=True, help="cuts.proposed.tsv to write")
    p.add_argument(
        "--cuts-out", help="also write the cut rows alone as a cuts.tsv (for segment)"
    )
    p.add_argument("--record", help="also write the index record (JSON list) here")
    p.add_argument("--speaker", help="speaker id (for --record's utterance ids)")
    p.add_argument("--figure", help="review figure (PNG) to write")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Propose, write, summarise."""
    for name in ("pre_roll_s", "post_roll_s"):
        if not 0.0 <= getattr(args, name) <= 5.0:
            raise CorpusError(f"--{name.replace('_', '-')} must be within 0-5 s")
    raw = Path(args.raw_dir)
    takes = read_takes(raw / "takes.tsv")
    if args.take not in takes:
        raise CorpusError(f"take {args.take!r} is not in takes.tsv", path=raw / "takes.tsv")
    inventory = read_inventory(args.inventory)
    script_path = Path(args.script) if args.script else raw / "script.tsv"
    script = read_script(script_path, takes, inventory)
    rows = script.get(args.take)
    if not rows:
        raise CorpusError(
            f"the script lists no prompts for take {args.take!r}", path=script_path
        )
    texts = read_texts(args.texts, inventory) if args.texts else None
    take = takes[args.take]
    probe = read_json(args.probe, "probe")
    sync = read_json(args.sync, "sync")
    if not isinstance(probe, dict) or not isinstance(sync, dict):
        raise CorpusError("probe and sync must be JSON objects", path=args.probe)
    for key in ("offset_s", "drift_ppm"):
        if key not in sync:
            raise CorpusError(f"the sync lacks {key}", path=args.sync)
    proposal = propose_take(
        take=args.take,
        pattern=args.pattern,
        script=rows,
        probe=probe,
        sync=sync,
        dat_path=raw / take.dat,
        c3d_path=raw / take.c3d,
        layout=read_layout(args.layout),
        pre_roll_s=args.pre_roll_s,
        post_roll_s=args.post_roll_s,
        texts=texts,
        probe_path=args.probe,
    )
    if args.record and not args.speaker:
        raise CorpusError("--record needs --speaker (the utterance ids hold it)")
    write_proposed(args.out, proposal.rows)
    cut_rows = [r for r in proposal.rows if r.tc_in is not None]
    if args.cuts_out:
        write_text_atomic(
            args.cuts_out,
            "item_id\ttake\ttc_in\ttc_out\n"
            + "".join(f"{r.item_id}\t{r.take}\t{r.tc_in}\t{r.tc_out}\n" for r in cut_rows),
        )
    if args.record:
        record = [
            {
                "utterance_id": f"{args.speaker}-{args.pattern}-{r.item_id}",
                "speaker": args.speaker,
                "pattern": args.pattern,
                "item_id": r.item_id,
                "cut_proposed": True,
                "cut_confidence": r.confidence,
                "cut_flags": ",".join(r.flags),
            }
            for r in cut_rows
        ]
        write_text_atomic(args.record, json.dumps(record, indent=1) + "\n")
    if args.figure:
        from corpus_tools.propose.figure import save_review_figure

        tc0 = int(probe["dv"]["runs"][0]["tc_first_frame"])
        save_review_figure(proposal, args.figure, tc0)
    kinds: dict[str, int] = {}
    for ev in proposal.events:
        kinds[ev.kind] = kinds.get(ev.kind, 0) + 1
    n_cut = sum(r.tc_in is not None for r in proposal.rows)
    print(
        f"take {args.take}: {len(proposal.utterances)} utterance(s) in "
        f"{len(proposal.events)} sound(s) ("
        + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items()))
        + f"); {n_cut} of {len(proposal.rows)} item(s) cut"
    )
    for row in proposal.rows:
        if row.flags:
            print(
                f"  {row.item_id}: {','.join(row.flags)} (confidence {row.confidence:.2f})"
            )
    for i, role in enumerate(proposal.roles):
        u = proposal.utterances[i]
        if role == "extra":
            print(f"  utterance at {u.onset_s:.3f}-{u.offset_s:.3f} s matches no prompt")
        elif role.startswith("retake:"):
            print(
                f"  {role.split(':', 1)[1]}: earlier reading at "
                f"{u.onset_s:.3f}-{u.offset_s:.3f} s not cut"
            )
    return 0
