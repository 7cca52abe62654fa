"""The raw session: inventory, marker layout, takes and cut list, and the probe of raw
files.

Read first: :mod:`.cutlist` (``takes.tsv`` and ``cuts.tsv``), then :mod:`.probe`.
Modules: ``inventory`` (the prompt list), ``layout`` (marker layouts per pattern),
``cutlist`` (takes and cuts tables), ``probe`` (header checks of a take's DV, C3D, DAT).
"""
