"""Cutting takes into utterances (rules ``plan`` and ``segment_*``).

Read first: :mod:`.plan` (cut rows to frame, sample and mocap indices), then
:func:`.clips.segment_take`. ``audio`` cuts and resamples the DAT onto the video clock.
"""
