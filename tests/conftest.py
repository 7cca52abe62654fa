"""Shared fixtures: the repository root, the shared test data, one sample session.

The sample session is made once per test run (session scope) and shared by every
test module that needs real raw files; generating it per module would multiply the
suite's run time. The shared sample build generates the same session with its own
``sample`` job, so once that build has started the session is copied from it
(:func:`sample_session`).

Run in parallel with pytest-xdist (``pytest -n 2``) the suite still makes that
session once: the workers share it through a file lock in the run's temporary root
(:func:`shared_tmp`). Tests are handed to the workers a module at a time (a module's
fixtures are built once); every test that reads the shared sample build goes to one
worker with the others (it builds it once, and the tests that edit and restore its
files never race the ones that read them); that build goes first, then the modules
that do not read the sample session (the other worker's work while the build makes
it), then the other builds (:func:`pytest_xdist_make_scheduler`, :func:`_rank`).
"""

from __future__ import annotations

import contextlib
import os
from collections import Counter
from collections.abc import Iterator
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

SAMPLE_BUILD_MODULES = (
    "tests/dataset/test_release_arrays.py",
    "tests/face/test_sample_clips.py",
    "tests/proxy/test_release_proxies.py",
    "tests/viewer/test_viewer_page.py",
    "tests/workflow/test_config_inputs.py",
    "tests/workflow/test_end_to_end.py",
    "tests/workflow/test_kill.py",
    "tests/workflow/test_slurm.py",
    "tests/workflow/test_timecode_break_build.py",
)
"""The modules whose tests read the shared sample build (:func:`sample_build`): in a
parallel run they go to one worker together (checked at collection)."""

BUILDS_FIRST = ("tests/workflow/test_propose_build.py", "tests/sync/test_sync.py")
"""The long modules that read the sample session, longest first (a whole build of its
own; the 30-minute sync case): a parallel run starts them (after the shared sample
build's tests and the modules that do not read the sample session) before the other
tests, so that no long module is left to run alone at the end. The sample session is
made meanwhile by the shared sample build's first job (:func:`sample_session`)."""


def _module_of(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def _work_unit(nodeid: str) -> str:
    """What one xdist worker runs in one go: a module, or every sample-build module."""
    module = _module_of(nodeid)
    return "sample_build" if module in SAMPLE_BUILD_MODULES else module


def _rank(nodeid: str, session_modules: set[str]) -> int:
    """The shared sample build's modules; then those that do not read the sample
    session (the other worker's work while that build generates it); then
    :data:`BUILDS_FIRST`; then the rest."""
    module = _module_of(nodeid)
    if module in SAMPLE_BUILD_MODULES:
        return 0
    if module not in session_modules:
        return 1
    return (
        2 + BUILDS_FIRST.index(module) if module in BUILDS_FIRST else len(BUILDS_FIRST) + 2
    )


@pytest.hookimpl(optionalhook=True, tryfirst=True)  # before xdist's own
def pytest_xdist_make_scheduler(config: pytest.Config, log):
    """``pytest -n N``: hand the workers whole work units (:func:`_work_unit`), in
    collection order (:func:`pytest_collection_modifyitems` puts the builds first).
    Another ``--dist`` mode than the default ``load`` is left to xdist.

    xdist's ``--dist loadgroup`` would group with ``xdist_group`` marks, but it renames
    the items' node ids, which pytest 9 no longer lets it do: its groups are ignored.
    """
    if config.getvalue("dist") != "load":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class WorkUnits(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return _work_unit(nodeid)

    config.option.loadscopereorder = False  # keep the order: longest builds first
    return WorkUnits(config, log)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]):
    """Every test of the shared sample build must be in a module listed in
    :data:`SAMPLE_BUILD_MODULES`; in an xdist worker the modules go in the order of
    :func:`_rank`. Without workers the order is as collected."""
    session_modules = set()
    for item in items:
        names = getattr(item, "fixturenames", ())
        uses_build = "sample_build" in names or "sample_build_made" in names
        if uses_build and _module_of(item.nodeid) not in SAMPLE_BUILD_MODULES:
            raise pytest.UsageError(
                f"{item.nodeid} reads the shared sample build: add its module to "
                "SAMPLE_BUILD_MODULES in tests/conftest.py"
            )
        if "sample_session" in names:
            session_modules.add(_module_of(item.nodeid))
    if os.environ.get("PYTEST_XDIST_WORKER"):
        items.sort(key=lambda item: _rank(item.nodeid, session_modules))  # stable


def shared_tmp(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run's temporary root: the basetemp, or under pytest-xdist the directory that
    holds every worker's basetemp (made afresh for each run, like the basetemp)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@contextlib.contextmanager
def run_lock(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``path`` (``flock``): one xdist worker at a time."""
    import fcntl

    with path.open("a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


SAMPLE_RAW = "sample-build-raw.txt"
"""In the run's temporary root (:func:`shared_tmp`): the path of the shared sample
build's raw session, written when that build starts."""

SAMPLE_BUILD_DONE = "sample-build.done"
"""In the run's temporary root: written when the shared sample build has ended."""


def _session_from_the_build(shared: Path, dest: Path, wait_s: float = 1800) -> bool:
    """Copy the shared sample build's raw session to ``dest``; False if there is none.

    That build's ``sample`` rule generates the very session :func:`sample_session`
    would (``corpus-tools sample --seed 2004 --items sample`` with every pattern and
    speaker ``SAMPLE``: the same bytes), and in a parallel run it is being made on
    the other worker. So this waits (at most ``wait_s``) while the build runs and
    the session is not there yet, and copies it (real copies: tests of the build edit
    its cut lists and restore them). A copy whose tables differ from the committed
    ``config/sample/SAMPLE/`` ones (the generator's, checked by test_end_to_end),
    e.g. one taken during such an edit, is thrown away: False.
    """
    import shutil
    import time

    pointer = shared / SAMPLE_RAW
    if not pointer.is_file():
        return False
    raw = Path(pointer.read_text(encoding="utf-8"))
    ready = raw / "truth" / "session.json"  # the generator renames the whole tree in
    deadline = time.monotonic() + wait_s
    while not ready.is_file():
        if (shared / SAMPLE_BUILD_DONE).is_file() or time.monotonic() > deadline:
            return False
        time.sleep(1.0)
    tmp = dest.with_name(dest.name + ".copying")
    if tmp.exists():
        shutil.rmtree(tmp)
    shutil.copytree(raw, tmp)
    tables = [f"{p}/{name}" for p in SAMPLE_PATTERNS for name in ("takes.tsv", "cuts.tsv")]
    committed = REPO / "config" / "sample" / "SAMPLE"
    if any((tmp / t).read_bytes() != (committed / t).read_bytes() for t in tables):
        shutil.rmtree(tmp)
        return False
    tmp.rename(dest)
    return True


@pytest.fixture(scope="session")
def sample_session(tmp_path_factory) -> Path:
    """The default sample session (seed 2004, every pattern), generated once per run.

    The probe, plan and segment tests all read it; generating it per module would
    multiply the suite's time by the number of modules. Parallel workers share one
    (the first to need it makes it, under a lock), and when the shared sample build
    (:func:`sample_build_made`) has started, that build's own ``sample`` rule makes
    it: it is copied from there (:func:`_session_from_the_build`) instead of being
    generated a second time.
    """
    from corpus_tools.sample.session import generate_session

    shared = shared_tmp(tmp_path_factory)
    root = shared / "sample-session-2004"
    with run_lock(root.parent / "sample-session-2004.lock"):
        ready = (root / "truth" / "session.json").is_file()  # generated atomically
        if not ready and not _session_from_the_build(shared, root):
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


def linked_copy(build: Path, dest: Path) -> Path:
    """A copy of a built workflow directory to run more jobs in, made in seconds.

    Hard links for the bulk (the jobs write their products atomically: new files, never
    into a linked one); real copies of what Snakemake or a shell redirect may rewrite in
    place (``.snakemake``, ``logs``, ``results/benchmarks``).
    """
    import shutil
    import subprocess

    subprocess.run(["cp", "-al", str(build), str(dest)], check=True)
    for sub in (".snakemake", "logs", "results/benchmarks"):
        if (build / sub).exists():
            shutil.rmtree(dest / sub)
            shutil.copytree(build / sub, dest / sub, symlinks=True)
    return dest


def run_snakemake(
    workdir: Path, *args: str, timeout: float = 1200, executor_plugins: bool = False
):
    """Run snakemake in ``workdir`` with the venv's executables on PATH: without the
    executor plugins unless ``executor_plugins`` (tests/snakemake_local.py)."""
    import subprocess
    import sys

    from snakemake_local import snakemake_argv

    bindir = str(Path(sys.executable).parent)
    env = {**os.environ, "PATH": bindir + os.pathsep + os.environ.get("PATH", "")}
    return subprocess.run(
        snakemake_argv(*args, executor_plugins=executor_plugins),
        cwd=workdir,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def planned_jobs(workdir: Path, *args: str) -> Counter:
    """The jobs `snakemake -n` plans in ``workdir``, counted by label: the rule name,
    and for a per-take job also ``<speaker>/<pattern>/<take>`` (``"segment
    SAMPLE/full/full_t1"``), read from each job's ``wildcards:`` line."""
    import re

    result = run_snakemake(workdir, "-n", *args)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text[-3000:]
    jobs: Counter = Counter()
    rule, wildcards = None, {}

    def count() -> None:
        if rule is None:
            return
        take = "/".join(wildcards.get(k, "") for k in ("speaker", "pattern", "take"))
        jobs[f"{rule} {take}" if "take" in wildcards else rule] += 1

    for line in text.splitlines():
        start = re.match(r"(?:local)?rule (\w+):$", line)
        if start:
            count()
            rule, wildcards = start.group(1), {}
        elif rule is not None and line.strip().startswith("wildcards:"):
            pairs = line.split(":", 1)[1].split(",")
            wildcards = dict(p.strip().split("=", 1) for p in pairs if "=" in p)
    count()
    return jobs


@pytest.fixture(scope="session")
def sample_build_made(tmp_path_factory) -> tuple[Path, dict | None]:
    """The shared sample build and the record of how it was made (None when it is a
    developer's own, ``CORPUS_SAMPLE_BUILD``): see :func:`sample_build`."""
    import json
    import shutil

    import yaml
    from killbuild import kill_and_resume

    existing = os.environ.get("CORPUS_SAMPLE_BUILD")
    if existing:
        return Path(existing), None
    cfg = yaml.safe_load((REPO / "config/config.yaml").read_text())
    release = f"{cfg['corpus']['name']}-{cfg['corpus']['version']}"
    root = tmp_path_factory.mktemp("e2e") / "収録 話者A"
    work = copy_workflow(root / "work flow")
    committed = work / "manifests" / release
    if committed.exists():
        shutil.rmtree(committed)
    spk = yaml.safe_load((work / "config/speakers/SAMPLE.yaml").read_text())
    shared = shared_tmp(tmp_path_factory)
    same = spk.get("sample") == {"seed": 2004, "items": "sample"} and spk["id"] == "SAMPLE"
    if same and tuple(spk["patterns"]) == SAMPLE_PATTERNS:  # sample_session's own
        (shared / SAMPLE_RAW).write_text(str(work / spk["raw"]), encoding="utf-8")
    try:  # its sample rule makes the suite's sample_session (see there)
        record = kill_and_resume(work, root / "killed-runs.log")
    finally:
        (shared / SAMPLE_BUILD_DONE).write_text("", encoding="utf-8")
    (root / "kill-record.json").write_text(json.dumps(record, indent=1), encoding="utf-8")
    assert record["returncode"] == 0, record["output"][-4000:]
    return work, record


@pytest.fixture(scope="session")
def sample_build(sample_build_made) -> Path:
    """``snakemake -c2`` on the default config in a scratch copy, once per test run.

    The end-to-end tests, the loader's and the viewer's all read this one build (its
    ``corpus/<name>-<version>`` release); building it per module would cost minutes
    each. The committed record is kept out of the copy's ``manifests/`` so that the
    release writes a fresh one to compare. It is built the hard way, as a fresh clone
    would be after a power cut: in a directory whose path has spaces and non-ASCII
    characters (``収録 話者A/work flow``), the raw session generated by the workflow's
    own ``sample`` rule, and killed outright up to four times on the way, each time
    unlocked and resumed (``tests/killbuild.py``; ``tests/workflow/test_kill.py``
    checks the record of the kills). So every test of the built sample also checks a
    resumed build.

    ``CORPUS_SAMPLE_BUILD=DIR`` uses an existing build there instead (a worktree after
    ``snakemake -c2``) for a quick run of the tests that only read the release; the
    end-to-end comparison with the record is then only as fresh as that build.
    """
    return sample_build_made[0]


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
