"""The bad-session catalogue: what a studio's disks hold, each case as a user meets it.

Every case is a copy of the sample session's forehead pattern (hard links to the shared
sample's files; a case that changes a file writes a new one) with one thing wrong or
awkward, run through the cheapest command that meets it as the workflow would:

* ``parse``: ``snakemake -n`` with the speaker's ``raw:`` pointing at the case (config
  and tables are read when the workflow starts);
* ``probe``: ``corpus-tools probe`` of the first take (the job that reads the headers);
* ``plan``: ``corpus-tools plan`` of the pattern (cut list against the takes, with the
  probes of the untouched files and the sync of the sample's truth); ``probe+plan``
  probes the first take's (changed) files first;
* ``sync``: ``corpus-tools sync`` of the first take;
* ``job``: ``snakemake -c1`` asked for the first take's probe: what a user sees of a
  failed job in the terminal (the profile's ``show-failed-logs`` prints its log).

A refused case must exit non-zero with a message naming the file at fault, print no
traceback and leave no output (no release directory, no product); an accepted case
(documented in its entry) must succeed. Either way no raw file changes (sizes, times and
the bytes of the small files are compared). ``chmod 000`` cannot make a file unreadable
for root (CI runs as root), so unreadable files are met as a dangling symbolic link (an
unmounted disk) and a symbolic-link loop instead.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
import yaml

from conftest import REPO, copy_workflow, run_snakemake, truth_plan_inputs
from corpus_tools import cli

LAYOUT = REPO / "config/layouts/atr137.tsv"
INVENTORY = REPO / "config/inventory.tsv"
PATTERN = "forehead"
T1, T2 = "forehead_t1", "forehead_t2"
DV1, C3D1, DAT = f"dv/{T1}.dv", f"mocap/{T1}.c3d", "dat/forehead_tape1.wav"


@dataclass(frozen=True)
class Case:
    """One raw session: ``edit(pattern_dir)`` breaks it; ``stage`` meets it.

    ``refused``: a regular expression the one-line message must match, and ``names`` the
    file (relative to the pattern directory, or a path fragment) it must name. None for
    ``refused`` means accepted (``accepted`` says why that is right).
    """

    stage: str
    edit: Callable[[Path], None]
    refused: str | None
    names: str | None = None
    accepted: str = ""


# ------------------------------------------------------------------------ file edits


def own(path: Path) -> Path:
    """Break the hard link to the shared sample before changing a file."""
    data = path.read_bytes()
    path.unlink()
    path.write_bytes(data)
    return path


def replace_bytes(rel: str, change: Callable[[bytes], bytes]) -> Callable[[Path], None]:
    def edit(d: Path) -> None:
        path = d / rel
        data = change(path.read_bytes())
        path.unlink()
        path.write_bytes(data)

    return edit


def replace_text(rel: str, change: Callable[[str], str]) -> Callable[[Path], None]:
    return replace_bytes(rel, lambda b: change(b.decode("utf-8")).encode("utf-8"))


def make_dir(rel: str) -> Callable[[Path], None]:
    def edit(d: Path) -> None:
        (d / rel).unlink()
        (d / rel).mkdir()

    return edit


def dangling(rel: str) -> Callable[[Path], None]:
    def edit(d: Path) -> None:
        (d / rel).unlink()
        (d / rel).symlink_to("/Volumes/Untitled/Session 1/" + Path(rel).name)

    return edit


def loop(rel: str) -> Callable[[Path], None]:
    def edit(d: Path) -> None:
        path = d / rel
        path.unlink()
        other = path.with_name("loop-" + path.name)
        other.symlink_to(path.name)
        path.symlink_to(other.name)

    return edit


def copy_from(rel: str, source: Callable[[Path], Path]) -> Callable[[Path], None]:
    """Replace ``rel`` with a copy of another file (of this or another session)."""

    def edit(d: Path) -> None:
        data = source(d).read_bytes()
        (d / rel).unlink()
        (d / rel).write_bytes(data)

    return edit


def write_wav(rel: str, make: Callable[[Path], tuple[np.ndarray, int, str]]):
    def edit(d: Path) -> None:
        data, rate, subtype = make(d)
        (d / rel).unlink()
        sf.write(d / rel, data, rate, subtype=subtype)

    return edit


def wav_first(seconds: float):
    """The tape's first ``seconds``, properly closed (the recorder stopped there)."""

    def make(d: Path):
        data, rate = sf.read(d / DAT, dtype="int16", frames=int(seconds * 48000))
        return data, rate, "PCM_16"

    return make


def rows_edit(rel: str, change: Callable[[list[list[str]]], None]):
    def text(t: str) -> str:
        rows = [ln.split("\t") for ln in t.splitlines()]
        change(rows)
        return "".join("\t".join(r) + "\n" for r in rows)

    return replace_text(rel, text)


def c3d_rewrite(frames: tuple[int, int] | None = None, subject: str | None = None):
    """The take's C3D written again: only mocap frames [a, b) (a capture stopped early),
    or with every label prefixed ``<subject>:``."""
    from corpus_tools.io.c3d import read_c3d, write_c3d
    from corpus_tools.timecode import format_timecode

    def edit(d: Path) -> None:
        trial = read_c3d(d / C3D1)
        a, b = frames or (0, trial.n_frames)
        (d / C3D1).unlink()
        write_c3d(
            d / C3D1,
            trial.labels,
            np.nan_to_num(trial.points[a:b], nan=0.0),
            residuals=np.where(np.isnan(trial.points[a:b, :, 0]), -1.0, 0.5),
            start_timecode=format_timecode(trial.start_tc_frame + a // 4),
            subject_prefix=subject,
        )

    return edit


def dv_frames(n: int) -> Callable[[Path], None]:
    """The take's DV, only its first ``n`` frames (120 000 bytes each)."""
    return replace_bytes(DV1, lambda b: b[: n * 120_000])


def rename_take_files(new: dict[str, str]) -> Callable[[Path], None]:
    """Give the first take's files other names and say so in takes.tsv."""

    def edit(d: Path) -> None:
        text = (d / "takes.tsv").read_text()
        for old, name in new.items():
            (d / old).rename(d / name)
            text = text.replace(old, name)
        (d / "takes.tsv").unlink()
        (d / "takes.tsv").write_text(text, encoding="utf-8")

    return edit


def both(*edits: Callable[[Path], None]) -> Callable[[Path], None]:
    def edit(d: Path) -> None:
        for e in edits:
            e(d)

    return edit


def finder_litter(d: Path) -> None:
    """What macOS leaves on an external disk."""
    for sub in ("", "dv", "mocap", "dat"):
        (d / sub / ".DS_Store").write_bytes(b"\x00\x00\x00\x01Bud1" + b"\x00" * 100)
    (d / "dv" / f"._{T1}.dv").write_bytes(b"\x00\x05\x16\x07" + b"\x00" * 4000)


def bad_cut_after_blank_lines(d: Path) -> None:
    lines = (d / "cuts.tsv").read_text().splitlines()
    item, take, tc_in, tc_out = lines[2].split("\t")
    lines[2] = "\t".join((item, take, tc_in.replace(";", ":"), tc_out))
    text = "\n".join([lines[0], lines[1], "", "", *lines[2:]]) + "\n"  # bad row on line 5
    (d / "cuts.tsv").unlink()
    (d / "cuts.tsv").write_text(text)


def delete(rel: str) -> Callable[[Path], None]:
    def edit(d: Path) -> None:
        path = d / rel
        shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()

    return edit


def session_file(pattern: str, rel: str) -> Callable[[Path], Path]:
    """A file of another pattern of the sample (another recording session)."""
    return lambda d: d.parent.parent.parent / "sample" / pattern / rel


def swap_columns(d: Path) -> None:
    rows = [ln.split("\t") for ln in (d / "cuts.tsv").read_text().splitlines()]
    text = "".join("\t".join([r[1], r[3], r[0], r[2]]) + "\n" for r in rows)
    (d / "cuts.tsv").unlink()
    (d / "cuts.tsv").write_text(text)


# --------------------------------------------------------------------------- the cases

CASES: dict[str, Case] = {
    # --- the raw directory and its tables, met when the workflow starts
    "raw-dir-missing": Case(
        "parse", lambda d: None, r"raw: .*nowhere does not exist", "SAMPLE.yaml"
    ),
    "raw-is-a-file": Case("parse", lambda d: None, r"is not a directory", "SAMPLE.yaml"),
    "pattern-dir-missing": Case(
        "parse", lambda d: shutil.rmtree(d), r"has no forehead/ directory", "SAMPLE.yaml"
    ),
    "takes-missing": Case("parse", delete("takes.tsv"), r"file not found", "takes.tsv"),
    "takes-is-a-directory": Case(
        "parse", make_dir("takes.tsv"), r"is a directory", "takes.tsv"
    ),
    "cuts-zero-length": Case(
        "parse", replace_bytes("cuts.tsv", lambda b: b""), r"empty table", "cuts.tsv"
    ),
    "cuts-utf16-from-excel": Case(
        "parse",
        replace_bytes("cuts.tsv", lambda b: b.decode().encode("utf-16")),
        r"line 1, column 1: byte 0xff is not UTF-8",
        "cuts.tsv",
    ),
    "take-listed-twice": Case(
        "parse",
        rows_edit("takes.tsv", lambda r: r.append(list(r[1]))),
        r"line 4: take 'forehead_t1' listed twice \(first on line 2\)",
        "takes.tsv",
    ),
    "bad-timecode-after-blank-lines": Case(
        "parse",
        bad_cut_after_blank_lines,
        r"line 5, column 3 \(tc_in\): .* does not match",
        "cuts.tsv",
    ),
    "takes-unknown-column": Case(
        "parse",
        rows_edit("takes.tsv", lambda r: [row.append("note") for row in r]),
        r"line 2: Additional properties are not allowed \('note' was unexpected\)",
        "takes.tsv",
    ),
    "dv-listed-but-absent": Case(
        "parse",
        replace_text("takes.tsv", lambda t: t.replace(f"dv/{T2}.dv", "dv/forehead_t3.dv")),
        r"takes.tsv: line 3: dv file dv/forehead_t3.dv does not exist",
        "dv/forehead_t3.dv",
    ),
    "cuts-bom-crlf-spaces-from-a-spreadsheet": Case(
        "parse",
        replace_bytes(
            "cuts.tsv",
            lambda b: b"\xef\xbb\xbf" + b.replace(b"\t", b" \t ").replace(b"\n", b" \r\n"),
        ),
        None,
        accepted="UTF-8 CSV export of a spreadsheet: BOM, CRLF, padded cells",
    ),
    # --- a job that fails in a build: its one-line error must reach the terminal
    "dv-truncated-in-a-build": Case(
        "job",
        replace_bytes(DV1, lambda b: b[: 3 * 120_000 + 500]),
        r"corpus-tools probe: error: .*cut mid-frame",
        DV1,
    ),
    # --- the take's files, met by its probe job
    "dv-zero-length": Case("probe", replace_bytes(DV1, lambda b: b""), r"empty", DV1),
    "dv-is-a-directory": Case("probe", make_dir(DV1), r"not a file", DV1),
    "dv-on-an-unmounted-disk": Case("probe", dangling(DV1), r"not found|no such", DV1),
    "dv-symlink-loop": Case("probe", loop(DV1), r"symbolic link|not found|loop", DV1),
    "dv-trailing-partial-frame": Case(
        "probe",
        replace_bytes(DV1, lambda b: b + b[:1000]),
        r"cut mid-frame: 1000 bytes",
        DV1,
    ),
    "dv-is-random-bytes": Case(
        "probe",
        replace_bytes(DV1, lambda b: np.random.default_rng(1).bytes(240_000)),
        r"not a DV file|not an NTSC DV",
        DV1,
    ),
    "dv-is-the-c3d": Case(
        "probe", copy_from(DV1, lambda d: d / C3D1), r"content is a C3D file", DV1
    ),
    "c3d-zero-length": Case("probe", replace_bytes(C3D1, lambda b: b""), r"empty", C3D1),
    "c3d-truncated-half": Case(
        "probe",
        replace_bytes(C3D1, lambda b: b[: len(b) // 2]),
        r"truncated|shorter|ends|not a C3D",
        C3D1,
    ),
    "c3d-is-a-directory": Case("probe", make_dir(C3D1), r"not a file", C3D1),
    "c3d-of-the-next-take": Case(
        "probe",
        copy_from(C3D1, lambda d: d / f"mocap/{T2}.c3d"),
        r"does not overlap the DV take",
        C3D1,
    ),
    "c3d-from-another-session": Case(
        "probe",
        copy_from(C3D1, session_file("full", "mocap/full_t1.c3d")),
        r"does not overlap the DV take",
        C3D1,
    ),
    "c3d-labels-with-a-subject-prefix": Case(
        "probe+plan",
        c3d_rewrite(subject="Speaker01"),
        None,
        accepted="Vicon Nexus writes 'Subject:marker' labels; the prefix is dropped",
    ),
    "c3d-random-bytes": Case(
        "probe",
        replace_bytes(C3D1, lambda b: np.random.default_rng(2).bytes(len(b))),
        r"not a C3D file",
        C3D1,
    ),
    "dat-zero-length": Case(
        "probe", replace_bytes(DAT, lambda b: b""), r"not a readable WAV file", DAT
    ),
    "dat-header-only": Case(
        "probe",
        write_wav(DAT, lambda d: (np.zeros((0, 2), np.int16), 48000, "PCM_16")),
        r"contains no audio samples",
        DAT,
    ),
    "dat-data-cut-off-by-a-full-disk": Case(
        "probe",
        replace_bytes(DAT, lambda b: b[: len(b) // 3]),
        r"truncated|shorter|data chunk|header says",
        DAT,
    ),
    "dat-float32": Case(
        "probe",
        write_wav(DAT, lambda d: (np.zeros((48000, 2), np.float32), 48000, "FLOAT")),
        r"sample format .*FLOAT.*expected PCM_16",
        DAT,
    ),
    "dat-is-a-directory": Case("probe", make_dir(DAT), r"not a file", DAT),
    "c3d-is-a-directory-at-start": Case(
        "parse",
        make_dir(C3D1),
        r"takes.tsv: line 2: c3d file mocap/forehead_t1.c3d is not a file",
        "takes.tsv",
    ),
    "dat-is-the-dv": Case(
        "probe", copy_from(DAT, lambda d: d / DV1), r"content is an NTSC DV file", DAT
    ),
    # --- the cut list against the takes, met by the plan job
    "cuts-header-only": Case(
        "plan",
        replace_text("cuts.tsv", lambda t: t.splitlines()[0] + "\n"),
        None,
        accepted="a pattern not cut yet: no items; coverage warns (an error for a real "
        "speaker, coverage: error)",
    ),
    "cuts-latin1": Case(
        "plan",
        replace_bytes("cuts.tsv", lambda b: b.replace(b"\n", b"\n# caf\xe9\n", 1)),
        r"line 2, column 6: byte 0xe9 is not UTF-8",
        "cuts.tsv",
    ),
    "cuts-columns-reordered": Case(
        "plan", swap_columns, None, accepted="columns are found by their header names"
    ),
    "cuts-comment-and-blank-lines": Case(
        "plan",
        replace_text("cuts.tsv", lambda t: "# session 3, take 1\n\n" + t + "\n\n"),
        None,
        accepted="'#' lines and blank lines are skipped (and counted)",
    ),
    "cuts-quoted-cells": Case(
        "plan",
        rows_edit("cuts.tsv", lambda r: r[1].__setitem__(0, f'"{r[1][0]}"')),
        None,
        accepted="a spreadsheet's quoted cell is its text",
    ),
    "cuts-trailing-tab": Case(
        "plan",
        rows_edit("cuts.tsv", lambda r: r[2].append("")),
        r"line 3, column 5: 5 fields, expected 4",
        "cuts.tsv",
    ),
    "cuts-spaces-for-tabs": Case(
        "plan",
        replace_text("cuts.tsv", lambda t: t.replace("\t", "    ")),
        r"missing column\(s\)",
        "cuts.tsv",
    ),
    "cuts-item-in-capitals": Case(
        "plan",
        rows_edit("cuts.tsv", lambda r: r[1].__setitem__(0, r[1][0].upper())),
        r"line 2, item A01: .*not an inventory id",
        "cuts.tsv",
    ),
    "cuts-take-in-other-case": Case(
        "plan",
        rows_edit("cuts.tsv", lambda r: r[1].__setitem__(1, "Forehead_t1")),
        r"take 'Forehead_t1' is missing from takes.tsv",
        "cuts.tsv",
    ),
    "cuts-frame-30": Case(
        "plan",
        rows_edit("cuts.tsv", lambda r: r[1].__setitem__(2, r[1][2][:-2] + "30")),
        r"line 2.*tc_in",
        "cuts.tsv",
    ),
    "cuts-zero-length-cut": Case(
        "plan",
        rows_edit("cuts.tsv", lambda r: r[1].__setitem__(3, r[1][2])),
        r"line 2.*tc_out \S+ is not after tc_in",
        "cuts.tsv",
    ),
    "cut-in-the-other-take": Case(
        "plan",
        rows_edit("cuts.tsv", lambda r: r[1].__setitem__(1, T2)),
        r"outside its DV take",
        "cuts.tsv",
    ),
    "takes-windows-backslashes": Case(
        "parse",
        replace_text("takes.tsv", lambda t: t.replace(f"dv/{T1}.dv", f"dv\\{T1}.dv")),
        r"takes.tsv: line 2: dv file dv\\forehead_t1.dv does not exist",
        "takes.tsv",
    ),
    "finder-litter-on-the-disk": Case(
        "plan", finder_litter, None, accepted=".DS_Store and ._ files are never read"
    ),
    "dv-capture-stopped-mid-take": Case(
        "probe+plan", dv_frames(60), r"runs past the end of its DV take", "cuts.tsv"
    ),
    "dat-recorder-stopped-mid-take": Case(
        "probe+plan",
        write_wav(DAT, wav_first(4.0)),
        r"outside its DAT tape|DAT",
        "cuts.tsv",
    ),
    "c3d-capture-stopped-mid-take": Case(
        "probe+plan", c3d_rewrite((0, 400)), r"outside its C3D trial|C3D", "cuts.tsv"
    ),
    "upper-case-extensions": Case(
        "probe+plan",
        rename_take_files({DV1: f"dv/{T1}.DV", C3D1: f"mocap/{T1}.C3D"}),
        None,
        accepted="FAT-formatted recorders write upper-case extensions",
    ),
    "non-ascii-and-spaces-in-file-names": Case(
        "probe+plan",
        rename_take_files({DV1: "dv/テイク 1.dv", C3D1: "mocap/テイク 1.c3d"}),
        None,
        accepted="file names in takes.tsv are any relative path",
    ),
    # --- the tape against the picture, met by the sync job
    "dat-silent-tape": Case(
        "sync",
        write_wav(DAT, lambda d: (np.zeros((48000 * 40, 2), np.int16), 48000, "PCM_16")),
        r"no clear match anywhere on the tape",
        "forehead_tape1",
    ),
}


# ------------------------------------------------------------------------ the runners


def _state(root: Path) -> dict[str, tuple]:
    """What must not change in a raw session: every file's size and mtime, small files'
    bytes (the hard-linked media are shared with the sample and compared by inode)."""
    out = {}
    for path in sorted(root.rglob("*")):
        if path.is_symlink() or not path.is_file():
            out[str(path)] = ("link" if path.is_symlink() else "dir",)
            continue
        st = path.stat()
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if st.st_size < 2e6 else ""
        out[str(path)] = (st.st_size, st.st_mtime_ns, st.st_ino, digest)
    return out


@pytest.fixture(scope="module")
def shared(sample_session, tmp_path_factory):
    """The sample's probes and truth syncs of the forehead pattern, and a workflow copy."""
    base = tmp_path_factory.mktemp("catalogue")
    probes, syncs = truth_plan_inputs(sample_session, PATTERN, base, LAYOUT)
    work = copy_workflow(base / "wf")
    return {"probes": probes, "syncs": syncs, "work": work, "base": base}


def _case_dir(sample_session: Path, tmp: Path) -> Path:
    """tmp/raw/SAMPLE/forehead: hard links to the sample's forehead files; other patterns
    of the sample reachable as tmp/sample/<pattern> (another session's files)."""
    (tmp / "sample").symlink_to(sample_session, target_is_directory=True)
    d = tmp / "raw" / "SAMPLE" / PATTERN
    shutil.copytree(sample_session / PATTERN, d, copy_function=os.link)
    return d


def _run_cli(argv: list[str]) -> tuple[int, str]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code
    return int(code or 0), err.getvalue() + out.getvalue()


def _probe(d: Path, out: Path, take: str = T1) -> tuple[int, str]:
    rows = [ln.split("\t") for ln in (d / "takes.tsv").read_text().splitlines()[1:]]
    _, dv, c3d, dat = next(r for r in rows if r[0] == take)
    argv = ["probe", "--take", take, "--pattern", PATTERN, "--layout", str(LAYOUT)]
    argv += ["--dv", str(d / dv), "--c3d", str(d / c3d), "--dat", str(d / dat)]
    return _run_cli([*argv, "--out", str(out)])


def _plan(d: Path, probes, syncs, out: Path) -> tuple[int, str]:
    argv = ["plan", "--raw-dir", str(d), "--speaker", "SAMPLE", "--pattern", PATTERN]
    argv += ["--inventory", str(INVENTORY), "--probe", *map(str, probes)]
    argv += ["--sync", *map(str, syncs), "--coverage", "warn"]
    return _run_cli([*argv, "--out", str(out / "plan.json"), "--coverage-out",
                     str(out / "coverage.tsv")])  # fmt: skip


def _parse(name: str, d: Path, work: Path, *args: str) -> tuple[int, str]:
    raw = d.parent
    if name == "raw-dir-missing":
        raw = d.parent.parent / "nowhere"
    elif name == "raw-is-a-file":
        raw = d.parent.parent / "session.zip"
        raw.write_bytes(b"PK\x03\x04")
    spk = yaml.safe_load((REPO / "config/speakers/SAMPLE.yaml").read_text())
    spk.pop("sample")
    spk.update(raw=str(raw), patterns=[PATTERN])
    (work / "config/speakers/SAMPLE.yaml").write_text(yaml.safe_dump(spk))
    result = run_snakemake(work, *(args or ("-n",)))
    return result.returncode, result.stdout + result.stderr


# the cases that run snakemake (a few seconds each) are slow; the others run in-process
CASE_PARAMS = [
    pytest.param(name, marks=pytest.mark.slow)
    if CASES[name].stage in ("parse", "job", "sync")
    else name
    for name in sorted(CASES)
]


@pytest.mark.parametrize("name", CASE_PARAMS)
def test_catalogue(name, shared, sample_session, tmp_path):
    case = CASES[name]
    d = _case_dir(sample_session, tmp_path)
    case.edit(d)
    before = _state(d)
    out = tmp_path / "out"
    out.mkdir()
    probes, syncs = list(shared["probes"]), list(shared["syncs"])
    if case.stage == "parse":
        code, text = _parse(name, d, shared["work"])
        assert not (shared["work"] / "corpus").exists()
    elif case.stage == "job":
        target = f"results/SAMPLE/{PATTERN}/probe/{T1}.json"
        code, text = _parse(name, d, shared["work"], "-c1", target)
        assert not (shared["work"] / target).exists()
        assert not (shared["work"] / "corpus").exists()
    elif case.stage == "probe":
        code, text = _probe(d, out / "probe.json")
    elif case.stage in ("plan", "probe+plan"):
        if case.stage == "probe+plan":
            code, text = _probe(d, out / "t1.probe.json")
            assert code == 0, f"the changed take must still probe: {text}"
            probes[0] = out / "t1.probe.json"
        code, text = _plan(d, probes, syncs, out)
    else:
        argv = ["sync", str(d / DV1), str(d / DAT), "--take", T1]
        code, text = _run_cli([*argv, "--out", str(out / "sync.json")])
    print(f"{name} [{case.stage}]: exit {code}: {text.strip()[-600:]}")
    assert "Traceback" not in text
    assert _state(d) == before, "a raw file changed"
    if case.refused is None:
        assert code == 0, f"accepted case refused: {text[-2000:]}"
        return
    assert code != 0, f"bad session accepted: {text[-2000:]}"
    import re

    assert re.search(case.refused, text), text[-2000:]
    assert case.names in text, f"message does not name {case.names}: {text[-2000:]}"
    if case.stage not in ("parse", "job"):
        products = [p.name for p in out.iterdir()]
        assert products in ([], ["t1.probe.json"]), f"output left behind: {products}"


def test_the_catalogue_is_big_and_mixed():
    assert len(CASES) >= 40
    stages = {c.stage for c in CASES.values()}
    assert stages == {"parse", "job", "probe", "plan", "probe+plan", "sync"}
    assert sum(c.refused is None for c in CASES.values()) >= 5
