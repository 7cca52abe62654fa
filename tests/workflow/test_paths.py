"""A raw session and a workflow directory whose paths hold spaces and non-ASCII text.

Studio disks are called `/Volumes/Untitled/Session 1` or `収録 話者A`: every path a rule
passes to `corpus-tools` must arrive as one argument. The sample session (generated once
per test run) is copied under such a directory and a chain of real jobs is run there; the
whole build in such paths is run by tests/workflow/test_kill.py.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from conftest import copy_workflow, run_snakemake

pytestmark = pytest.mark.slow

AWKWARD = "収録 話者A"


def awkward_workflow(base: Path, raw_source: Path) -> tuple[Path, Path]:
    """A workflow copy in ``base/収録 話者A/work flow`` reading a raw session copied to
    ``base/収録 話者A/raw disk/Session 1`` (a captured session: no ``sample:``)."""
    root = base / AWKWARD
    work = copy_workflow(root / "work flow")
    raw = root / "raw disk" / "Session 1"
    shutil.copytree(raw_source, raw, ignore=shutil.ignore_patterns("truth"))
    path = work / "config/speakers/SAMPLE.yaml"
    spk = yaml.safe_load(path.read_text())
    spk.pop("sample")
    spk["raw"] = str(raw)
    path.write_text(yaml.safe_dump(spk, allow_unicode=True), encoding="utf-8")
    return work, raw


def test_jobs_run_with_spaces_and_non_ascii_in_every_path(tmp_path, sample_session):
    work, raw = awkward_workflow(tmp_path, sample_session)
    before = {
        p: p.read_bytes() for p in raw.rglob("*") if p.is_file() and p.stat().st_size < 1e6
    }
    dry = run_snakemake(work, "-n", "-p", "-c1")
    assert dry.returncode == 0, dry.stderr[-3000:]
    # probe, sync, segment, reference and normalize of one take; the face figure
    targets = (
        "results/SAMPLE/forehead/records/forehead_t1.normalize.json",
        "results/SAMPLE/full/facemap_assignment.png",
    )
    result = run_snakemake(work, "-c2", *targets)
    assert result.returncode == 0, (result.stdout + result.stderr)[-4000:]
    records = json.loads((work / targets[0]).read_text())
    assert records and all(r["n_mocap_frames"] > 0 for r in records)
    probe = json.loads(
        (work / "results/SAMPLE/forehead/probe/forehead_t1.json").read_text()
    )
    assert probe["take"] == "forehead_t1"
    for path, data in before.items():
        assert path.read_bytes() == data, f"raw file changed: {path}"
