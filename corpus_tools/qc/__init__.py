"""Quality control: per-take summaries and the pattern's tables and figures (report.smk).

Read first: :mod:`.measures` (what is measured), then :mod:`.take_summary` and
:mod:`.figures` (matplotlib; imported only by the ``qc`` command).
"""
