"""``corpus-tools sync DV DAT``: offset and clock drift of a DAT tape against one take.

Prints the result as JSON (see :class:`corpus_tools.sync.SyncResult`) and, with ``--out``
and ``--figure``, writes it and its QC figure atomically. A fit the data cannot support
(the tape does not contain the take, too few confident windows, a residual above
``--max-residual-ms``) is refused with exit status 2 and a message naming take and tape;
nothing is written then.

A DV take whose timecode breaks (frames dropped in capture, a camera restart) is synced
as its timecode runs (:func:`corpus_tools.sync.estimate_sync_runs`); one line per run
goes to standard error.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.io.dv import TimecodeRun
from corpus_tools.sync import BLOCK_FRAMES, SyncParams, estimate_sync, estimate_sync_runs

_DEFAULTS = SyncParams()


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``sync`` sub-command."""
    p = subparsers.add_parser(
        "sync",
        help="offset and clock drift of a DAT tape against a take's DV audio",
        description=(
            "Locate the take on the whole DAT tape (coarse envelope search), measure lags "
            "in windows along the take (GCC-PHAT), fit t_dat = offset + (1 + drift) * "
            "t_video robustly, and print the result as JSON. DV is the take's DV file (or "
            "a WAV of its audio track, 48 kHz); DAT is the tape's 48 kHz 16-bit stereo WAV."
        ),
    )
    p.add_argument("dv", metavar="DV", help="the take's DV file (or a WAV of its audio)")
    p.add_argument("dat", metavar="DAT", help="the DAT tape (WAV)")
    p.add_argument("--take", help="take name (default: the DV file's stem)")
    p.add_argument("--out", help="also write the JSON here (atomically)")
    p.add_argument("--figure", help="write the QC figure (PNG) here (atomically)")
    p.add_argument(
        "--max-residual-ms",
        type=float,
        default=_DEFAULTS.max_residual_ms,
        help="refuse a fit whose window residual RMS exceeds this (%(default)s ms)",
    )
    p.add_argument(
        "--min-windows",
        type=int,
        default=_DEFAULTS.min_windows,
        help="refuse a fit on fewer confident windows (%(default)s)",
    )
    p.add_argument(
        "--window-s", type=float, default=_DEFAULTS.window_s, help="window (%(default)s s)"
    )
    p.add_argument(
        "--hop-s",
        type=float,
        default=_DEFAULTS.hop_s,
        help="window spacing (%(default)s s; doubled as needed to keep at most "
        f"{_DEFAULTS.max_windows} windows)",
    )
    p.add_argument(
        "--acoustic-delay-s",
        type=float,
        default=_DEFAULTS.acoustic_delay_s,
        help="how much later the camera mic hears the speaker than the DAT mics "
        "(s, >= 0 when the camera is farther; added to the offset so it refers to the "
        "picture; %(default)s)",
    )
    p.add_argument(
        "--max-drift-ppm",
        type=float,
        default=_DEFAULTS.max_drift_ppm,
        help="largest plausible clock drift (%(default)s ppm)",
    )
    p.add_argument(
        "--dat-channel",
        default="0",
        choices=("0", "1", "mix"),
        help="DAT channel to correlate: 0 overhead cardioid, 1 chest omni, mix (0)",
    )
    p.set_defaults(func=run)
    return p


def _video_blocks(path: str) -> Iterator[np.ndarray]:
    if Path(path).suffix.lower() == ".wav":
        from corpus_tools.io import wav

        wav.probe_wav(path, channels=None)
        return wav.iter_blocks(path, BLOCK_FRAMES)
    from corpus_tools.io import dv

    return dv.iter_dv_audio(path, BLOCK_FRAMES)


def _timecode_runs(path: str) -> tuple[TimecodeRun, ...]:
    """The DV file's timecode runs (one for a WAV of the camera audio)."""
    from corpus_tools.io import dv

    if Path(path).suffix.lower() == ".wav":
        return (TimecodeRun(0, 0, 0),)
    return dv.timecode_runs(dv.read_frame_timecodes(path))


def run(args: argparse.Namespace) -> int:
    """Estimate, print, write."""
    try:
        params = SyncParams(
            window_s=args.window_s,
            hop_s=args.hop_s,
            max_residual_ms=args.max_residual_ms,
            min_windows=args.min_windows,
            acoustic_delay_s=args.acoustic_delay_s,
            max_drift_ppm=args.max_drift_ppm,
            dat_channel=None if args.dat_channel == "mix" else int(args.dat_channel),
        )
    except ValueError as exc:
        raise CorpusError(f"bad sync parameters: {exc}") from None
    take = args.take or Path(args.dv).stem
    runs = _timecode_runs(args.dv)
    if len(runs) > 1:
        from corpus_tools.io.dv import iter_dv_audio_range

        result = estimate_sync_runs(
            lambda i: iter_dv_audio_range(
                args.dv, runs[i].dv_first_frame, runs[i].n_frames
            ),
            runs,
            args.dat,
            params=params,
            take=take,
            dat_name=Path(args.dat).stem,
        )
        for run in result.runs:
            print(
                f"corpus-tools sync: take {take}: timecode run {run.tc_first}-"
                f"{run.tc_end} (DV frames from {run.dv_first_frame}): DAT offset "
                f"{run.offset_s:.6f} s, {run.windows_used} windows, timecode off by "
                f"{run.timecode_error_ms:.3f} ms ({result.runs_fit})",
                file=sys.stderr,
            )
    else:
        result = estimate_sync(
            _video_blocks(args.dv),
            args.dat,
            params=params,
            take=take,
            dat_name=Path(args.dat).stem,
        )
    text = json.dumps(result.to_json_dict(), indent=2) + "\n"
    if args.figure:
        from corpus_tools.sync.figure import save_sync_figure

        save_sync_figure(result, args.figure)
    if args.out:
        write_text_atomic(args.out, text)
    print(text, end="")
    return 0
