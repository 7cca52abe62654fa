"""Config tables are inputs: an edit re-runs the jobs that read them, and nothing else.

Each of the marker layout, the inventory, the prompt texts, the face mesh and the face
placement is edited in the built sample (``conftest.sample_build``), and `snakemake -n`
must plan exactly the jobs that read it plus the jobs downstream of them. Every edit is
undone with the file's bytes *and* modification time, so the build is up to date again
for the next test (checked). The texts edit is then built: the release refuses to
overwrite the version and names the subtree that changed. Also: every documented
setting reaches the command it sets.
"""

from __future__ import annotations

import contextlib
import os
from collections import Counter
from pathlib import Path

import pytest
import yaml

from conftest import planned_jobs, run_snakemake

pytestmark = pytest.mark.slow

TAKES = [f"{p}_t{n}" for p in ("full", "half", "forehead") for n in (1, 2)]
FACE_TAKES = [t for t in TAKES if not t.startswith("forehead")]


def _per_take(rule: str, takes) -> Counter:
    """One job of ``rule`` per take (labels as conftest.planned_jobs writes them); the
    forehead pattern's takes are normalized by normalize_head (no face markers)."""

    def label(t: str) -> str:
        name = "normalize_head" if rule == "normalize" and t not in FACE_TAKES else rule
        return f"{name} SAMPLE/{t.rsplit('_', 1)[0]}/{t}"

    return Counter({label(t): 1 for t in takes})


def planned(work: Path) -> Counter:
    """Jobs `snakemake -n` would run (conftest.planned_jobs: per take for take jobs)."""
    return planned_jobs(work)


@contextlib.contextmanager
def edited(path: Path, change):
    """Edit ``path`` with ``change(text) -> text``; restore bytes and mtime afterwards."""
    data, stat = path.read_bytes(), path.stat()
    new = change(data.decode())
    assert new != data.decode()
    path.write_text(new, encoding="utf-8")
    try:
        yield
    finally:
        path.write_bytes(data)
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))


@pytest.fixture(scope="module")
def work(sample_build, tmp_path_factory) -> Path:
    """The shared sample build; a copy when it is a developer's own build
    (CORPUS_SAMPLE_BUILD), which these tests must not edit."""
    if os.environ.get("CORPUS_SAMPLE_BUILD"):
        import shutil

        copy = tmp_path_factory.mktemp("config-inputs") / "wf"
        shutil.copytree(sample_build, copy, symlinks=True)
        sample_build = copy
    # bring the build up to date (another module may have edited and restored a file)
    result = run_snakemake(sample_build, "-c2")
    assert result.returncode == 0, result.stderr[-3000:]
    assert planned(sample_build) == Counter()
    return sample_build


def _replace_line(text: str, start: str, change) -> str:
    lines = text.split("\n")
    i = next(n for n, ln in enumerate(lines) if ln.startswith(start))
    lines[i] = change(lines[i])
    return "\n".join(lines)


RELEASE_JOBS = Counter({"release": 1, "viewer": 2, "all": 1})
"""The release and what reads it (one viewer page per face pattern)."""

FACE_JOBS = (
    _per_take("facemap", FACE_TAKES) + Counter({"facemap_figure": 2, "qc": 2})
) + RELEASE_JOBS


def test_layout_edit_reruns_every_job_that_reads_it(work):
    """The layout is read by probe (so everything after it), reference, normalize,
    facemap, QC: an edited template position re-runs all but the sample generator."""
    layout = work / "config/layouts/atr137.tsv"
    move = lambda ln: ln.replace("\t15\t52\t41.9", "\t15.5\t52\t41.9")  # noqa: E731
    with edited(layout, lambda t: _replace_line(t, "forehead_l_1\t", move)):
        jobs = planned(work)
    every = Counter({"plan": 3, "reference": 3, "qc": 3})
    every += Counter({"fit_tape_drift": 3})  # one DAT tape per pattern, after sync
    every += Counter({"facemap_figure": 2}) + RELEASE_JOBS
    for rule in ("probe", "sync", "segment", "proxy", "normalize", "qc_take"):
        every += _per_take(rule, TAKES)
    every += _per_take("facemap", FACE_TAKES)
    assert jobs == every
    assert planned(work) == Counter()


def test_inventory_edit_reruns_the_takes_of_the_changed_item(work):
    """a01 is cut in the first take of each pattern: those takes' jobs, the plans, QC and
    the release re-run; probe, sync, reference and the other takes do not."""
    inventory = work / "config/inventory.tsv"
    recat = lambda ln: ln.replace("\tsentence\t", "\tword\t")  # noqa: E731
    with edited(inventory, lambda t: _replace_line(t, "a01\t", recat)):
        jobs = planned(work)
    first = [t for t in TAKES if t.endswith("_t1")]
    want = Counter({"plan": 3, "qc": 3}) + RELEASE_JOBS
    for rule in ("segment", "proxy", "normalize", "qc_take"):
        want += _per_take(rule, first)
    want += _per_take("facemap", [t for t in first if t in FACE_TAKES])
    assert jobs == want
    assert planned(work) == Counter()


@pytest.mark.parametrize("name", ["template.obj", "template_placement.tsv"])
def test_face_mesh_and_placement_edits_rerun_the_face_jobs(work, name):
    path = work / "config/face" / name
    old, new = (
        ("\nv 0.000 63.000 43.536\n", "\nv 0.000 63.100 43.536\n")
        if name.endswith(".obj")
        else ("\t15.00\t52.00\t41.90", "\t15.10\t52.00\t41.90")
    )
    change = lambda t: t.replace(old, new, 1)  # noqa: E731
    with edited(path, change):
        jobs = planned(work)
    assert jobs == FACE_JOBS
    assert planned(work) == Counter()


def _set_texts(work: Path, value) -> None:
    path = work / "config/config.yaml"
    config = yaml.safe_load(path.read_text())
    config["texts"] = value
    path.write_text(yaml.safe_dump(config, sort_keys=False))


def test_texts_edit_reruns_the_release_which_names_the_changed_subtree(work):
    texts = work / "config/texts.tsv"
    texts.write_text("item_id\ttext\na01\tあらゆる現実を\n", encoding="utf-8")
    config = work / "config/config.yaml"
    original = config.read_bytes()
    try:
        _set_texts(work, "config/texts.tsv")
        assert planned(work) == RELEASE_JOBS
        result = run_snakemake(work, "-c1")
        assert result.returncode != 0
        text = result.stdout + result.stderr
        # the index (top-level subtree ".") changed under the same version: refused
        assert "bump the version" in text or "differs" in text, text[-3000:]
        assert "utterances.parquet" in text or "'.'" in text or " . " in text, text[-3000:]
        assert "Traceback" not in text
        with edited(texts, lambda t: t.replace("あらゆる", "あらゆる ")):
            assert planned(work) == RELEASE_JOBS
    finally:
        config.write_bytes(original)
        texts.unlink()
    rebuilt = run_snakemake(work, "-c2")  # the receipt back, release unchanged
    assert rebuilt.returncode == 0, rebuilt.stderr[-3000:]
    assert planned(work) == Counter()


def test_every_documented_setting_reaches_its_command(tmp_path):
    """normalize.pose_smooth_s, min_refs, max_rms_mm, min_singular_mm and the speaker's
    reference_frame appear, quoted, in the commands the workflow would run."""
    from conftest import copy_workflow

    work = copy_workflow(tmp_path / "wf")
    path = work / "config/config.yaml"
    config = yaml.safe_load(path.read_text())
    config["normalize"].update(
        pose_smooth_s=0.0, min_refs=4, max_rms_mm=2.5, min_singular_mm=6.0
    )
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    spk = work / "config/speakers/SAMPLE.yaml"
    spk.write_text(spk.read_text() + "reference_frame: {full: 7}\n")
    result = run_snakemake(work, "-n", "-p")
    assert result.returncode == 0, result.stderr[-3000:]
    commands = [ln for ln in result.stdout.splitlines() if "corpus-tools " in ln]
    normalize = [c for c in commands if "corpus-tools normalize" in c]
    reference = [c for c in commands if "corpus-tools reference" in c]
    assert len(normalize) == 6 and len(reference) == 3
    for cmd in normalize:
        assert "--pose-smooth-s 0.0" in cmd and "--min-refs 4" in cmd
        assert "--max-rms-mm 2.5" in cmd and "--min-singular-mm 6.0" in cmd
    for cmd in reference:
        assert "--min-singular-mm 6.0" in cmd
        assert ("--frame 7" in cmd) == ("--pattern full" in cmd)
    config["normalize"].update(min_refs=2)
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    refused = run_snakemake(work, "-n")
    assert refused.returncode != 0 and "min_refs" in refused.stdout + refused.stderr
