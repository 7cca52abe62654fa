"""Where a release's payload files come from: a staging tree or the take directories.

The payload is ``data/<speaker>/<pattern>/<kind>/<item>.<ext>``. Its files are found in
one of two layouts, both read into a :class:`Staging` (payload path -> source file):

* a **staging tree** laid out exactly as the payload (``<speaker>/<pattern>/<kind>/...``),
  :meth:`Staging.from_tree`;
* the **take directories** the workflow's take jobs write, one per take and kind:
  ``<root>/<speaker>/<pattern>/<take>/<kind>/<item>.<ext>``
  (:meth:`Staging.from_take_dirs`): each file goes to ``<speaker>/<pattern>/<kind>/``,
  the take level dropped, so the same payload comes from a handful of declared
  directories per take instead of one declared file per utterance and kind.

Either way the release hard-links each source file into the payload (same inode: the
digest cache, keyed on inode, size and mtime, knows it). Temporary files of killed
writers (:func:`corpus_tools.atomic.is_temp_name`) are left out (and deleted unless
asked not to), and so is the workflow's stamp file in a take directory
(:data:`WORKFLOW_STAMP`); any other hidden file, or a name a manifest cannot hold, is
refused.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from corpus_tools.atomic import is_temp_name
from corpus_tools.errors import CorpusError
from corpus_tools.release.index import INDEX_NAME
from corpus_tools.release.manifest import check_payload_path, list_files

WORKFLOW_STAMP = ".snakemake_timestamp"
"""The file Snakemake puts into a ``directory()`` output when its job completes (the
directory's modification time for the DAG); never payload."""


@dataclass(frozen=True)
class Staging:
    """The payload's source files.

    Attributes
    ----------
    files
        Payload path relative to ``data/`` (``F01/full/video/a01.dv``) -> source file,
        sorted by payload path.
    stale
        Temporary files of killed writers found (and left out), as source paths.
    where
        The directory named in messages (the staging tree, or the take directories'
        common parent).
    take_dirs
        The take directories read (empty for a staging tree).
    """

    files: dict[str, Path]
    stale: tuple[str, ...]
    where: Path
    take_dirs: tuple[Path, ...] = ()

    @classmethod
    def from_tree(cls, staging: str | os.PathLike[str], *, remove_temps: bool) -> Staging:
        """Every file of a tree laid out as the payload."""
        root = Path(staging)
        if not root.is_dir():
            raise CorpusError("staging directory does not exist", path=root)
        files: dict[str, Path] = {}
        stale: list[str] = []
        for rel in list_files(root):
            if is_temp_name(rel.rsplit("/", 1)[-1]):
                stale.append(rel)
            else:
                files[rel] = root / rel
        if remove_temps:
            for rel in stale:
                (root / rel).unlink(missing_ok=True)
        return cls._checked(files, stale, root, ())

    @classmethod
    def from_take_dirs(
        cls, take_dirs: Iterable[str | os.PathLike[str]], *, remove_temps: bool
    ) -> Staging:
        """The files of take directories ``.../<speaker>/<pattern>/<take>/<kind>/``.

        Each directory's last four path components name the speaker, pattern, take and
        kind; its files (no sub-directories) go to ``<speaker>/<pattern>/<kind>/``. An
        item found in two takes of the same pattern is refused (its two files would be
        one payload path).
        """
        dirs = tuple(Path(d) for d in take_dirs)
        if not dirs:
            raise CorpusError("no take directories given")
        files: dict[str, Path] = {}
        stale: list[str] = []
        for kind_dir in dirs:
            if not kind_dir.is_dir():
                raise CorpusError("take directory does not exist", path=kind_dir)
            parts = kind_dir.absolute().parts
            if len(parts) < 5:
                raise CorpusError(
                    "a take directory is <speaker>/<pattern>/<take>/<kind>", path=kind_dir
                )
            speaker, pattern, _take, kind = parts[-4:]
            for entry in sorted(os.scandir(kind_dir), key=lambda e: e.name):
                path = kind_dir / entry.name
                if entry.name == WORKFLOW_STAMP:
                    continue
                if is_temp_name(entry.name):
                    stale.append(str(path))
                    if remove_temps:
                        path.unlink(missing_ok=True)
                    continue
                if not entry.is_file():
                    raise CorpusError(
                        "a take directory holds files only, not this", path=path
                    )
                rel = f"{speaker}/{pattern}/{kind}/{entry.name}"
                if rel in files:
                    raise CorpusError(
                        f"{rel} comes from two take directories ({files[rel]} and this)",
                        path=path,
                    )
                files[rel] = path
        common = Path(os.path.commonpath([str(d.absolute().parents[3]) for d in dirs]))
        return cls._checked(files, stale, common, dirs)

    @classmethod
    def _checked(
        cls,
        files: dict[str, Path],
        stale: list[str],
        where: Path,
        take_dirs: tuple[Path, ...],
    ) -> Staging:
        for rel, path in files.items():
            check_payload_path(rel, where=path.parent)
        if INDEX_NAME in files:
            raise CorpusError(
                f"{INDEX_NAME} at the top of staging would clash with the index the "
                "release writes; remove it",
                path=files[INDEX_NAME],
            )
        if not files:
            raise CorpusError("staging directory holds no files", path=where)
        return cls(dict(sorted(files.items())), tuple(stale), where, take_dirs)

    def source_of(self, rel: str, take: str | None = None) -> Path:
        """Where the payload file ``rel`` is (or would be, for a missing file of
        ``take``): for messages."""
        if rel in self.files:
            return self.files[rel]
        if self.take_dirs and take is not None:
            speaker, pattern, kind, name = rel.split("/", 3)
            return self.where / speaker / pattern / take / kind / name
        return self.where / rel

    def contains(self, path: Path) -> bool:
        """Whether ``path`` lies inside the staging tree or a take directory."""
        resolved = path.resolve()
        roots = self.take_dirs or (self.where,)
        return any(resolved.is_relative_to(r.resolve()) for r in roots)
