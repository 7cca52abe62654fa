"""Head-motion removal (rules ``reference_*`` and ``normalize_*``).

Read first: :mod:`.normalize`. ``rigid`` is the weighted rigid fit (Kabsch/Umeyama),
``reference`` the per-pattern reference pose, ``gapfill`` the short-gap filling.
"""
