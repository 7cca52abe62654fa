"""Shared fixtures: the repository root, the shared test data, one sample session.

The sample session is generated once per test run (session scope) and shared by every
test module that needs real raw files; generating it per module would multiply the
suite's run time.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def shared_testdata() -> Path:
    """``../shared/testdata`` beside the repository (or $CORPUS_TESTDATA); skip if absent."""
    env = os.environ.get("CORPUS_TESTDATA")
    path = Path(env) if env else REPO.parent / "shared" / "testdata"
    if not path.is_dir():
        pytest.skip(f"shared test data not found at {path}")
    return path
