"""Write files so that a failed job leaves no partial output.

Every product is written to a temporary name in the same directory and renamed into place
only when it is complete; ``os.replace`` is atomic on one file system, so a reader (or a
Snakemake re-run) sees either the old file, no file, or the whole new file. Start with
:func:`atomic_path`.

A process killed outright (SIGKILL, the OOM killer, a cluster preemption, a power cut)
cannot remove its temporary file: ``.<name>.<8 random characters>.part`` stays beside the
target. :func:`is_temp_name` recognises exactly that pattern (and nothing else: a foreign
hidden file is not ours to delete), and :func:`remove_stale_temps` deletes such leftovers
below a directory, so that a directory scan (the release's staging scan) never trips
over a dead writer's file.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Iterator
from pathlib import Path

_TEMP_SUFFIX = ".part"
_TEMP_NAME = re.compile(r"^\.(?P<target>.+)\.[a-z0-9_]{8}\.part$")
"""What :func:`atomic_path` names its temporary files: ``tempfile.mkstemp`` with prefix
``.<name>.`` and suffix ``.part`` puts 8 characters from ``[a-z0-9_]`` between them."""


def is_temp_name(name: str) -> bool:
    """True if ``name`` (a file name, no directory) is an :func:`atomic_path` temporary."""
    return _TEMP_NAME.match(name) is not None


def remove_stale_temps(root: str | os.PathLike[str]) -> list[Path]:
    """Delete every :func:`atomic_path` temporary file below ``root``; return them.

    Call it only where no writer can be running (a directory whose writers have all
    finished: the release's staging tree once every take job is done). A writer whose
    temporary file is removed under it fails at its rename, never writes a wrong file.
    """
    removed = []
    for dirpath, _dirnames, filenames in os.walk(root):
        for fn in filenames:
            if is_temp_name(fn):
                path = Path(dirpath) / fn
                path.unlink(missing_ok=True)
                removed.append(path)
    return sorted(removed)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left untouched.
    Parent directories are created.
    """
    import tempfile  # here, not at the top: readers of products.py never pay for it

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=_TEMP_SUFFIX, dir=target.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        # mkstemp makes the file owner-only; give products the usual umask permissions
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _umask() -> int:
    """The process umask (reading it means setting it; restore it at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` through :func:`atomic_path`."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` through :func:`atomic_path`."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="\n")
