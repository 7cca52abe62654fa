"""Open a release directory and list its utterances.

:func:`open_release` reads ``data/utterances.parquet`` (the index: one row per
utterance, see ``docs/DATA.md``) and nothing else, so opening is cheap; with
``verify=True`` it first re-hashes every payload file against ``manifest-sha256.txt``
(:func:`corpus_tools.release.bag.verify_release`) and refuses a copy that differs.
"""

from __future__ import annotations

import fnmatch
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

from corpus_tools.dataset.utterance import Utterance
from corpus_tools.errors import CorpusError

INDEX = Path("data") / "utterances.parquet"

Selector = str | Iterable[str] | None
"""A filter value: one glob pattern (``"w*"``), a collection of them, or None (any)."""


def _matches(value: object, selector: Selector) -> bool:
    if selector is None:
        return True
    patterns = [selector] if isinstance(selector, str) else list(selector)
    text = "" if value is None else str(value)
    return any(fnmatch.fnmatchcase(text, p) for p in patterns)


class Release:
    """A released corpus: its index and its utterances.

    Iterating yields every :class:`Utterance` in index order; ``release[uid]`` returns
    one by its id (``<speaker>-<pattern>-<item>``).
    """

    def __init__(self, root: Path, records: list[dict[str, object]]) -> None:
        self.root = root
        self.data_dir = root / "data"
        self._utterances = [Utterance(r, self.data_dir) for r in records]
        self._by_id = {u.utterance_id: u for u in self._utterances}

    def __len__(self) -> int:
        return len(self._utterances)

    def __iter__(self) -> Iterator[Utterance]:
        return iter(self._utterances)

    def __getitem__(self, utterance_id: str) -> Utterance:
        try:
            return self._by_id[utterance_id]
        except KeyError:
            raise CorpusError(
                "no such utterance in the release", path=self.root, item=utterance_id
            ) from None

    def __repr__(self) -> str:
        return f"Release({str(self.root)!r}, {len(self)} utterances)"

    @property
    def speakers(self) -> tuple[str, ...]:
        """Speaker ids, sorted."""
        return tuple(sorted({u.speaker for u in self._utterances}))

    @property
    def patterns(self) -> tuple[str, ...]:
        """Marker patterns present, sorted."""
        return tuple(sorted({u.pattern for u in self._utterances}))

    def utterances(
        self,
        *,
        speaker: Selector = None,
        pattern: Selector = None,
        category: Selector = None,
        item: Selector = None,
    ) -> list[Utterance]:
        """The utterances matching every given filter, in index order.

        Each filter is a glob pattern (``fnmatch``, case-sensitive) or a collection of
        them: ``release.utterances(pattern="full", item="w*")``.
        """
        return [
            u
            for u in self._utterances
            if _matches(u.speaker, speaker)
            and _matches(u.pattern, pattern)
            and _matches(u.category, category)
            and _matches(u.item_id, item)
        ]

    def verify(self) -> None:
        """Re-hash every payload file; :class:`CorpusError` naming what differs."""
        from corpus_tools.release.bag import verify_release

        report = verify_release(self.root)
        if not report.ok:
            raise CorpusError(
                "release does not match its manifest: " + report.summary(max_paths=5),
                path=self.root,
            )


def open_release(path: str | os.PathLike[str], *, verify: bool = False) -> Release:
    """Open ``<corpus_root>/<name>-<version>`` (or its ``data/`` directory).

    ``verify``: re-hash every payload file against the manifest first (one read of the
    whole release) and raise :class:`CorpusError` if any is missing, extra or changed.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = Path(path)
    if root.name == "data" and (root / "utterances.parquet").is_file():
        root = root.parent
    index = root / INDEX
    if not index.is_file():
        raise CorpusError(f"not a release: no {INDEX.as_posix()}", path=root)
    release_records: list[dict[str, object]]
    try:
        release_records = pq.ParquetFile(index).read().to_pylist()
    except (OSError, pa.ArrowException) as exc:
        raise CorpusError(f"cannot read the utterance index ({exc})", path=index) from None
    release = Release(root, release_records)
    if verify:
        release.verify()
    return release
