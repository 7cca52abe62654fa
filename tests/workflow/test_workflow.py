"""The Snakemake workflow as a user runs it: config validation and job planning."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import yaml

from conftest import copy_workflow, planned_jobs, run_snakemake


def _set_config(workdir: Path, change) -> None:
    path = workdir / "config" / "config.yaml"
    config = yaml.safe_load(path.read_text())
    change(config)
    path.write_text(yaml.safe_dump(config, sort_keys=False))


def test_dry_run_plans_jobs_per_take(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    jobs = planned_jobs(work)
    # one segment/normalize job per take, never per utterance
    takes = {
        (p, line.split("\t")[0])
        for p in ("full", "half", "forehead")
        for line in (work / "config/sample/SAMPLE" / p / "takes.tsv")
        .read_text()
        .splitlines()[1:]
    }
    assert len(takes) >= 6
    for pattern, take in takes:
        assert jobs[f"segment SAMPLE/{pattern}/{take}"] == 1
        normalize = "normalize" if pattern != "forehead" else "normalize_head"
        assert jobs[f"{normalize} SAMPLE/{pattern}/{take}"] == 1
    assert sum(n for job, n in jobs.items() if job.startswith("segment")) == len(takes)


def test_config_typo_is_refused_with_the_key(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    _set_config(work, lambda c: c["sync"].update({"windw_s": 2.0}))
    result = run_snakemake(work, "-n")
    assert result.returncode != 0
    assert "windw_s" in result.stderr + result.stdout


def test_speaker_typo_is_refused_with_file_and_key(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    path = work / "config/speakers/SAMPLE.yaml"
    path.write_text(path.read_text().replace("coverage:", "coverag:"))
    result = run_snakemake(work, "-n")
    assert result.returncode != 0
    text = result.stderr + result.stdout
    assert "SAMPLE.yaml" in text and "coverag" in text


def test_unlisted_speaker_file_is_refused(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    _set_config(work, lambda c: c["speakers"].append("F99"))
    result = run_snakemake(work, "-n")
    assert result.returncode != 0
    assert "F99" in result.stderr + result.stdout


def test_second_speaker_takes_one_file_and_one_line(tmp_path, sample_session):
    """A captured session of one pattern (hard links to the suite's sample session's
    forehead files) added as speaker F02: its file and one line in the config."""
    work = copy_workflow(tmp_path / "wf")
    raw = tmp_path / "raw" / "F02"
    shutil.copytree(sample_session / "forehead", raw / "forehead", copy_function=os.link)
    (work / "config/speakers/F02.yaml").write_text(
        yaml.safe_dump(
            {
                "id": "F02",
                "raw": str(raw),
                "patterns": ["forehead"],
                "layout": "config/layouts/atr137.tsv",
                "coverage": "warn",
            }
        )
    )
    _set_config(work, lambda c: c["speakers"].append("F02"))
    jobs = planned_jobs(work)
    f02_takes = [
        line.split("\t")[0]
        for line in (raw / "forehead/takes.tsv").read_text().splitlines()[1:]
    ]
    assert f02_takes
    for take in f02_takes:
        assert jobs[f"segment F02/forehead/{take}"] == 1


def test_proxies_and_viewer_can_be_switched_off(tmp_path):
    """proxy.enabled / viewer.enabled false: no proxy or viewer job is planned, and the
    release's command lists no video_mp4 directory or proxy record."""
    work = copy_workflow(tmp_path / "wf")

    def off(config):
        config["proxy"]["enabled"] = False
        config["viewer"]["enabled"] = False

    _set_config(work, off)
    jobs = planned_jobs(work)
    assert not [job for job in jobs if job.startswith(("proxy", "viewer"))], jobs
    takes = sum(
        len((work / "config/sample/SAMPLE" / p / "takes.tsv").read_text().splitlines()) - 1
        for p in ("full", "half", "forehead")
    )
    assert sum(n for job, n in jobs.items() if job.startswith("segment ")) == takes
    assert jobs["release"] == 1
    result = run_snakemake(work, "-n", "-p")
    assert result.returncode == 0, result.stderr[-2000:]
    release = [
        line for line in result.stdout.splitlines() if "corpus-tools release" in line
    ]
    assert len(release) == 1, result.stdout[-2000:]
    assert "/full_t1/video" in release[0] and "/full_t1/face" in release[0]
    assert "video_mp4" not in release[0] and ".proxy.json" not in release[0]
