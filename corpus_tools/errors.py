"""One exception type for every known kind of bad input.

A user who feeds the pipeline a truncated DV file or a cut list with a typo must be told
which file, which line or item, and what is wrong. Raising :class:`CorpusError` (never a
bare ``ValueError``) lets the command line print exactly that and exit non-zero without a
traceback, and lets tests match the message.
"""

from __future__ import annotations

from os import PathLike


class CorpusError(Exception):
    """Bad input that the pipeline recognises and refuses.

    Parameters
    ----------
    message
        What is wrong, in words a user can act on.
    path
        The file at fault, if there is one.
    item
        The line, item id, take or marker at fault (``"line 12"``, ``"a01"``).
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | PathLike[str] | None = None,
        item: str | None = None,
    ) -> None:
        self.message = message
        self.path = None if path is None else str(path)
        self.item = item
        super().__init__(str(self))

    def __str__(self) -> str:
        where = [p for p in (self.path, self.item) if p]
        return ": ".join([*where, self.message])
