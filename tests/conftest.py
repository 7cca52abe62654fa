"""Shared fixtures: the repository root, the shared test data, one sample session.

The sample session is generated once per test run (session scope) and shared by every
test module that needs real raw files; generating it per module would multiply the
suite's run time.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


IN_CI = os.environ.get("CI", "").lower() in ("true", "1", "yes")
"""CI services set CI=true; there ``../shared`` is always present, so tests that need it
fail instead of skipping when it is not."""


def skip_or_fail(message: str) -> None:
    """Skip a test whose data is missing, or fail it in CI (where it must be there)."""
    if IN_CI:
        pytest.fail(f"{message} (CI must have it)")
    pytest.skip(message)


@pytest.fixture(scope="session")
def shared_testdata() -> Path:
    """``../shared/testdata`` beside the repo (or $CORPUS_TESTDATA).

    Absent on a developer's clone: the tests that need it are skipped. In CI (``CI`` set
    to true, as CI services do) it is always there, so its absence is a failure, never a
    silent skip.
    """
    env = os.environ.get("CORPUS_TESTDATA")
    path = Path(env) if env else REPO.parent / "shared" / "testdata"
    if not path.is_dir():
        skip_or_fail(f"shared test data not found at {path}")
    return path


SAMPLE_PATTERNS = ("full", "half", "forehead")


@pytest.fixture(scope="session")
def sample_session(tmp_path_factory) -> Path:
    """The default sample session (seed 2004, every pattern), generated once per run.

    The probe, plan and segment tests all read it; generating it per module would
    multiply the suite's time by the number of modules.
    """
    from corpus_tools.sample.session import generate_session

    root = tmp_path_factory.getbasetemp() / "sample-session-2004"
    if not (root / "truth" / "session.json").is_file():  # generated atomically
        generate_session(root, seed=2004, items="sample", patterns=SAMPLE_PATTERNS)
    return root


def truth_plan_inputs(
    sample_session: Path, pattern: str, out: Path, layout: Path
) -> tuple[list[Path], list[Path]]:
    """Probe JSONs of a pattern's takes and sync JSONs made from the sample's *truth*.

    Plan and segment tests use them so that what they measure is the cut itself, not the
    sync estimate.
    """
    import csv
    import json

    from corpus_tools.session.cutlist import read_takes
    from corpus_tools.session.probe import probe_take

    raw = sample_session / pattern
    with (sample_session / "truth" / "sync.tsv").open(newline="") as handle:
        rows = list(csv.DictReader(handle, delimiter="\t"))
    probes, syncs = [], []
    for take in read_takes(raw / "takes.tsv").values():
        doc = probe_take(
            take.take,
            dv=raw / take.dv,
            c3d=raw / take.c3d,
            dat=raw / take.dat,
            pattern=pattern,
            layout=layout,
        )
        probes.append(out / f"{take.take}.probe.json")
        probes[-1].write_text(json.dumps(doc))
        row = next(r for r in rows if r["take"] == take.take)
        sync = {"take": take.take, "dat": row["dat"]}
        sync |= {"offset_s": float(row["offset_s"]), "drift_ppm": float(row["drift_ppm"])}
        syncs.append(out / f"{take.take}.sync.json")
        syncs[-1].write_text(json.dumps(sync))
    return probes, syncs


WORKFLOW_FILES = ("Snakefile", "workflow", "config", "manifests")


def copy_workflow(dest: Path) -> Path:
    """Copy what `snakemake` needs from the repository into ``dest`` (a working dir).

    Tests run the workflow in a copy so that they never touch the developer's
    ``results/``, ``resources/`` or ``corpus/`` and can change config freely.
    """
    import shutil

    dest.mkdir(parents=True, exist_ok=True)
    for name in WORKFLOW_FILES:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns("__pycache__"))
        elif src.is_file():
            shutil.copy2(src, dest / name)
    (dest / "profiles").symlink_to("workflow/profiles")
    return dest


def run_snakemake(workdir: Path, *args: str, timeout: float = 1200):
    """Run snakemake in ``workdir`` with the venv's executables on PATH."""
    import subprocess
    import sys

    bindir = str(Path(sys.executable).parent)
    env = {**os.environ, "PATH": bindir + os.pathsep + os.environ.get("PATH", "")}
    return subprocess.run(
        [str(Path(bindir) / "snakemake"), *args],
        cwd=workdir,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.fixture(scope="session")
def sample_build(tmp_path_factory, request) -> Path:
    """``snakemake -c2`` on the default config in a scratch copy, once per test run.

    The end-to-end tests, the loader's and the viewer's all read this one build (its
    ``corpus/<name>-<version>`` release); building it per module would cost minutes
    each. The committed record is kept out of the copy's ``manifests/`` so that the
    release writes a fresh one to compare. The raw session is a copy of
    :func:`sample_session` (the generator with the sample rule's seed, items and
    patterns), so the suite generates it once; the workflow's own ``sample`` rule, from
    a fresh clone, is built by ``tests/workflow/test_kill.py``.

    ``CORPUS_SAMPLE_BUILD=DIR`` uses an existing build there instead (a worktree after
    ``snakemake -c2``) for a quick run of the tests that only read the release; the
    end-to-end comparison with the record is then only as fresh as that build.
    """
    import shutil

    import yaml

    existing = os.environ.get("CORPUS_SAMPLE_BUILD")
    if existing:
        return Path(existing)

    cfg = yaml.safe_load((REPO / "config/config.yaml").read_text())
    release = f"{cfg['corpus']['name']}-{cfg['corpus']['version']}"
    work = copy_workflow(tmp_path_factory.mktemp("e2e") / "wf")
    committed = work / "manifests" / release
    if committed.exists():
        shutil.rmtree(committed)
    speaker = yaml.safe_load((work / "config/speakers/SAMPLE.yaml").read_text())
    raw = request.getfixturevalue("sample_session")  # not needed with CORPUS_SAMPLE_BUILD
    shutil.copytree(raw, work / speaker["raw"])  # a copy: the e2e tests edit its cuts
    result = run_snakemake(work, "-c2")
    assert result.returncode == 0, result.stderr[-4000:]
    return work


@pytest.fixture(scope="session")
def sample_release(sample_build) -> Path:
    """The sample build's release directory (``corpus/<name>-<version>``)."""
    (release,) = (sample_build / "corpus").iterdir()
    return release


def render_test_pattern(frame_index: int) -> np.ndarray:
    """A (480, 720, 3) uint8 RGB test picture that changes with ``frame_index``.

    Colour bars with a moving bar; for the DV reader's tests (the sample generator draws
    real faces).
    """
    img = np.empty((480, 720, 3), np.uint8)
    bars = np.array(
        [[191, 191, 191], [191, 191, 0], [0, 191, 191], [0, 191, 0],
         [191, 0, 191], [191, 0, 0], [0, 0, 191]], dtype=np.uint8,
    )  # fmt: skip
    img[:] = bars[np.arange(720) * 7 // 720][None, :, :]
    x = (int(frame_index) * 8) % 720
    img[:, x : x + 16] = 255
    y = (int(frame_index) * 3) % 480
    img[y : y + 8, :] = 16
    return img
