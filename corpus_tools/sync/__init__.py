"""Sync of a take's DAT audio to its DV audio: offset and clock drift (rule ``sync``).

Read first: :func:`estimate_sync` (its docstring has the method and references). The
parts are private modules, one concept each: ``_params`` (parameters, result, refusal),
``_audio`` (sources), ``_stream`` (streaming filters), ``_gcc`` (GCC-PHAT),
``_coarse`` (coarse tape search), ``_fit`` (robust fit, joint tape fit), ``_jumps``
(piecewise sync of a lag line that jumps), ``_driver``, and ``_runs``
(:func:`estimate_sync_runs`: a take whose DV timecode breaks, synced as its runs) and
``_tape`` (:func:`fit_tape`: one drift over the takes of a tape, each take checked).
``figure`` draws the lag line for the QC report (imports matplotlib: not imported here).
"""

from corpus_tools.sync._audio import ArrayAudio, AudioSource, WavAudio
from corpus_tools.sync._driver import estimate_sync
from corpus_tools.sync._fit import fit_tape_drift
from corpus_tools.sync._params import (
    BLOCK_FRAMES,
    RunSync,
    SyncParams,
    SyncRefusedError,
    SyncResult,
)
from corpus_tools.sync._runs import estimate_sync_runs
from corpus_tools.sync._tape import DISAGREE_SE, TakeOnTape, TapeFit, fit_tape

__all__ = [
    "BLOCK_FRAMES",
    "DISAGREE_SE",
    "ArrayAudio",
    "AudioSource",
    "RunSync",
    "SyncParams",
    "SyncRefusedError",
    "SyncResult",
    "TakeOnTape",
    "TapeFit",
    "WavAudio",
    "estimate_sync",
    "estimate_sync_runs",
    "fit_tape",
    "fit_tape_drift",
]
