"""``corpus-tools proxy``: a take's MP4 proxies (H.264 + AAC) from its DV and WAV clips."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.proxy.encode import PRESETS, ProxySettings, encode_proxy
from corpus_tools.release.index import load_records
from corpus_tools.reuse import ReuseStore, file_identity, fingerprint


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``proxy`` sub-command."""
    p = subparsers.add_parser(
        "proxy",
        help="encode a take's utterances as browser-playable MP4 (H.264 + AAC)",
        description=(
            "For every utterance in the take's segment records, encode <data-dir>/video/"
            "<item>.dv with <data-dir>/audio/<item>.wav into <data-dir>/video_mp4/"
            "<item>.mp4 (atomically; frame count, frame rate and the audio edit list "
            "checked), then write the take's proxy records."
        ),
    )
    p.add_argument(
        "--segment-records", required=True, metavar="F.json",
        help="the take's records from corpus-tools segment (items and frame counts)",
    )  # fmt: skip
    p.add_argument(
        "--data-dir",
        required=True,
        help="the take's directory (results/takes/<speaker>/<pattern>/<take>)",
    )
    p.add_argument("--records", required=True, metavar="F.json", help="records to write")
    p.add_argument("--preset", default=ProxySettings.preset, choices=PRESETS)
    p.add_argument("--crf", type=int, default=ProxySettings.crf)
    p.add_argument("--keyint", type=int, default=ProxySettings.keyint, help="frames")
    p.add_argument("--audio-kbps", type=int, default=ProxySettings.audio_kbps)
    p.add_argument(
        "--reuse-dir",
        help="keep the MP4s here by fingerprint and reuse those of unchanged clips "
        "(corpus_tools.reuse; default: encode every clip)",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Encode every utterance of the take; one log line each."""
    settings = ProxySettings(
        preset=args.preset, crf=args.crf, keyint=args.keyint, audio_kbps=args.audio_kbps
    )
    data = Path(args.data_dir)
    (data / "video_mp4").mkdir(parents=True, exist_ok=True)
    store = ReuseStore(args.reuse_dir)
    out = []
    for rec in load_records([args.segment_records]):
        uid = rec["utterance_id"]
        item, n = rec.get("item_id"), rec.get("n_video_frames")
        if not isinstance(item, str) or not isinstance(n, int) or n < 1:
            raise CorpusError(
                "segment record needs item_id and n_video_frames >= 1",
                path=args.segment_records,
                item=uid,
            )
        video, audio = data / "video" / f"{item}.dv", data / "audio" / f"{item}.wav"
        final = {"video_mp4": data / "video_mp4" / f"{item}.mp4"}
        key = fingerprint(
            "proxy", dataclasses.asdict(settings), item, n,
            file_identity(video), file_identity(audio),
        )  # fmt: skip
        if store.fetch(key, final):
            print(f"{uid}: unchanged, reused", flush=True)
            out.append({"utterance_id": uid})
            continue
        check = encode_proxy(
            video, audio, final["video_mp4"], n_frames=n, settings=settings
        )
        store.keep(key, final)
        print(
            f"{uid}: {check.n_frames} frames, {check.n_audio_samples} audio samples "
            f"(+{check.audio_priming_samples} priming), {check.size_bytes} bytes",
            flush=True,
        )
        out.append({"utterance_id": uid})
    store.prune()
    write_text_atomic(args.records, json.dumps(out, indent=1) + "\n")
    return 0
