"""CORPUS_TOOLS_RUSAGE: each command appends its CPU time, children included."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from corpus_tools import cli


def test_a_failing_command_still_reports_its_cpu(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "rusage dir ü" / "r.jsonl"
    out.parent.mkdir()
    monkeypatch.setenv("CORPUS_TOOLS_RUSAGE", str(out))
    assert cli.main(["verify", str(tmp_path / "no release")]) == 2
    (line,) = out.read_text().splitlines()
    rec = json.loads(line)
    assert rec["argv"] == ["verify", str(tmp_path / "no release")]
    assert rec["cpu_s"] >= rec["own_cpu_s"] > 0 and rec["maxrss_mb"] > 0


def test_children_cpu_is_counted(tmp_path: Path, monkeypatch) -> None:
    """A waited-for child's CPU (ffmpeg, a worker) is in cpu_s, not in own_cpu_s."""
    out = tmp_path / "r.jsonl"
    monkeypatch.setenv("CORPUS_TOOLS_RUSAGE", str(out))
    code = (
        "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.5: pass\n"
    )
    # in a fresh interpreter, so that this test process's earlier children do not count
    script = (
        "import subprocess, sys\n"
        f"subprocess.run([sys.executable, '-c', {code!r}], check=True)\n"
        "from corpus_tools import cli\n"
        "cli._record_rusage(['child-test'])\n"
    )
    subprocess.run([sys.executable, "-c", script], check=True)
    rec = json.loads(out.read_text().splitlines()[0])
    assert rec["argv"] == ["child-test"]
    assert rec["cpu_s"] - rec["own_cpu_s"] >= 0.45


@pytest.mark.parametrize("value", ["", None])
def test_unset_writes_nothing(tmp_path: Path, monkeypatch, value) -> None:
    if value is None:
        monkeypatch.delenv("CORPUS_TOOLS_RUSAGE", raising=False)
    else:
        monkeypatch.setenv("CORPUS_TOOLS_RUSAGE", value)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["verify", str(tmp_path / "none")]) == 2
    assert list(tmp_path.iterdir()) == []
