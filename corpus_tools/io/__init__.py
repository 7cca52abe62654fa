"""Readers and writers, one module per file format (DV, C3D, WAV)."""
