"""Checks of values that arrive from configuration, tables or the command line.

Read :func:`check_option` first: every reader that takes one of a fixed set of words
(a pattern, a category, a method, a mode) checks it here, so the message has one form.
Modelled on MNE-Python's ``mne.utils._check_option``.
"""

from __future__ import annotations

from collections.abc import Collection
from os import PathLike
from typing import TypeVar

from corpus_tools.errors import CorpusError

T = TypeVar("T")


def check_option(
    name: str,
    value: T,
    allowed: Collection[T],
    *,
    path: str | PathLike[str] | None = None,
    item: str | None = None,
) -> T:
    """Return ``value`` if it is one of ``allowed``; refuse it otherwise.

    Parameters
    ----------
    name
        What the value is, as the message should say it (``"pattern"``,
        ``"marker 'jaw_l_1': region"``).
    value, allowed
        The value given and the values accepted (their order is the message's).
    path, item
        Where the value came from, for the :class:`~corpus_tools.errors.CorpusError`.

    Examples
    --------
    >>> check_option("mode", "warn", ("warn", "error"))
    'warn'
    >>> check_option("mode", "loud", ("warn", "error"))
    Traceback (most recent call last):
    ...
    corpus_tools.errors.CorpusError: mode 'loud' is not one of warn, error
    """
    if value not in allowed:
        choices = ", ".join(str(a) for a in allowed)
        raise CorpusError(f"{name} {value!r} is not one of {choices}", path=path, item=item)
    return value
