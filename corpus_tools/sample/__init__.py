"""The sample session: a synthetic raw session with its ground truth (speech, acoustics, motion)."""
