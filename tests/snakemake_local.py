"""``snakemake`` as a ``.[workflow]`` install (the README build) runs it: no executors.

Run as ``python -P tests/snakemake_local.py ARGS`` (what :func:`snakemake_argv`
builds): the ``snakemake`` command line, with Snakemake's plugin discovery shown no
``snakemake_executor_plugin_*`` package. The test environment (``.[dev]``) has the SLURM
executor plugin for tests/workflow/test_slurm.py, and Snakemake imports every installed
executor plugin at each start; that one imports pandas and pyarrow, about 1.4 s of CPU of
a 4 s ``snakemake -n`` here, and the suite starts Snakemake about a hundred times. The
local executor is built in, so a local build or dry run is the one a ``.[workflow]``
install makes; the SLURM test runs the real ``snakemake`` script.
"""

from __future__ import annotations

import pkgutil
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

_iter_modules = pkgutil.iter_modules
_HIDDEN = "snakemake_executor_plugin_"


def snakemake_argv(*args: str, executor_plugins: bool = False) -> list[str]:
    """The command line of ``snakemake ARGS`` in this venv: through this module, or with
    ``executor_plugins`` the installed ``snakemake`` script (for ``--executor slurm``)."""
    if executor_plugins:
        return [str(Path(sys.executable).parent / "snakemake"), *args]
    return [sys.executable, "-P", str(Path(__file__).resolve()), *args]


def _without_executor_plugins(
    path: Iterable[str] | None = None, prefix: str = ""
) -> Iterator[pkgutil.ModuleInfo]:
    return (m for m in _iter_modules(path, prefix) if not m.name.startswith(_HIDDEN))


if __name__ == "__main__":
    pkgutil.iter_modules = _without_executor_plugins
    from snakemake.cli import main

    sys.argv[0] = "snakemake"
    main()
