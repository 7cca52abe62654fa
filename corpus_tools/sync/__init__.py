"""Sync of a take's DAT audio to its DV audio: offset and clock drift (rule ``sync``).

Read first: :func:`estimate_sync`. ``figure`` draws the lag line for the QC report
(imports matplotlib: not imported here).
"""

from corpus_tools.sync._core import (
    BLOCK_FRAMES,
    ArrayAudio,
    AudioSource,
    SyncParams,
    SyncRefusedError,
    SyncResult,
    WavAudio,
    estimate_sync,
    fit_tape_drift,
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
