"""The docstring examples of the modules that teach by example run as tests."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = (
    "corpus_tools.checks",
    "corpus_tools.cpu",
    "corpus_tools.timecode",
    "corpus_tools.headmotion.rigid",
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0
