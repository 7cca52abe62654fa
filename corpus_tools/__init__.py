"""corpus_tools: build an audio-visual speech corpus with facial motion capture.

The library behind the Snakemake workflow. Every stage is a module of pure, typed
functions (arrays and paths in, results out) and a ``corpus-tools`` sub-command; nothing
here imports Snakemake, so each stage can be tested and run by hand on its own.
"""

__version__ = "0.1.0"
