"""Sync of a take's DAT audio to its DV audio: offset and clock drift (rule ``sync``).

Read first: :func:`estimate_sync` (its docstring has the method and references). The
parts are private modules, one concept each: ``_params`` (parameters, result, refusal),
``_audio`` (sources), ``_stream`` (streaming filters), ``_gcc`` (GCC-PHAT),
``_coarse`` (coarse tape search), ``_fit`` (robust fit, joint tape fit), ``_jumps``
(piecewise sync of a lag line that jumps) and ``_driver``.
``figure`` draws the lag line for the QC report (imports matplotlib: not imported here).
"""

from corpus_tools.sync._audio import ArrayAudio, AudioSource, WavAudio
from corpus_tools.sync._driver import estimate_sync
from corpus_tools.sync._fit import fit_tape_drift
from corpus_tools.sync._params import (
    BLOCK_FRAMES,
    SyncParams,
    SyncRefusedError,
    SyncResult,
)

__all__ = [
    "BLOCK_FRAMES",
    "ArrayAudio",
    "AudioSource",
    "SyncParams",
    "SyncRefusedError",
    "SyncResult",
    "WavAudio",
    "estimate_sync",
    "fit_tape_drift",
]
