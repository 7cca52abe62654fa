"""Command-line front ends, one module per stage (see :mod:`corpus_tools.cli`)."""
