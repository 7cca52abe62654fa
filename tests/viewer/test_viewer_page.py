"""The viewer page in headless Chromium (Debian's package), on the sample release.

Both modes are checked: the embedded page (one file) and the linked page (its media in
``<page>_files/``, here moved with its page to a directory whose name has a space and
non-ASCII letters). Each page is loaded with ``#check-all`` (the page loads every
utterance once and writes a JSON summary into ``#status``); the test reads it from
``--dump-dom``, reads the console lines Chromium logs to stderr, and takes a
screenshot. Chromium comes from Debian (``apt-get install -y chromium``, done by
``.ci/run``); without it the test fails in CI and is skipped elsewhere with that
instruction.
"""

from __future__ import annotations

import base64
import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from corpus_tools.dataset import open_release
from corpus_tools.face.gltf import load_glb_clip
from corpus_tools.viewer.page import write_pages

pytestmark = pytest.mark.slow

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # WebGL without a GPU: Chromium's software renderer, which it no longer picks on its
    # own without this (it logs a deprecation message to the console instead)
    "--enable-unsafe-swiftshader",
)


# the software GL driver's performance notes ("GPU stall due to ReadPixels") reach the
# console log too; they are the renderer's, not the page's, and say nothing is wrong
DRIVER_NOTE = re.compile(
    r'CONSOLE.*"\[\.WebGL-[0-9a-fx]+\]GL Driver Message \(OpenGL, Performance'
)


@pytest.fixture(scope="module")
def chromium() -> str:
    path = shutil.which("chromium")
    if path is None:
        message = "chromium not installed: apt-get update && apt-get install -y chromium"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return path


def _run(chromium: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [chromium, *FLAGS, f"--user-data-dir={profile}", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def pages(sample_release, tmp_path_factory) -> list[Path]:
    out = tmp_path_factory.mktemp("viewer")
    release = open_release(sample_release)
    written = write_pages(release, out, pattern=["full", "half"])
    for page in written:  # the release's MP4 proxies are what the pages play
        assert '"video_source":"proxy"' in page.read_text()
        assert not page.with_name(page.stem + "_files").exists()  # embedded: one file
    return written


@pytest.fixture(scope="module")
def linked_pages(sample_release, tmp_path_factory) -> list[Path]:
    """Pages written linked, then moved with their _files to an awkward directory."""
    release = open_release(sample_release)
    out = tmp_path_factory.mktemp("viewer-linked")
    written = write_pages(release, out / "first", pattern=["full", "half"], embed_max_mb=0)
    moved = out / "moved here – Überprüfung"
    shutil.copytree(out / "first", moved)
    shutil.rmtree(out / "first")
    return [moved / page.name for page in written]


def _status(chromium: str, page: Path, profile: Path) -> tuple[dict, list[str]]:
    """Load the page with #check-all: its status JSON and the console lines."""
    result = _run(
        chromium,
        profile,
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=30000",
        "--dump-dom",
        page.as_uri() + "#check-all",
    )
    assert result.returncode == 0, result.stderr[-2000:]
    found = re.search(r'<pre id="status">(.*?)</pre>', result.stdout, re.S)
    assert found, "the page wrote no status"
    console = [
        line
        for line in result.stderr.splitlines()
        if ":CONSOLE" in line and not DRIVER_NOTE.search(line)
    ]
    return json.loads(html.unescape(found.group(1))), console


def test_linked_page_holds_no_media_and_its_files_are_the_release_s(
    linked_pages, sample_release
):
    release = open_release(sample_release)
    for page in linked_pages:
        text = page.read_text()
        assert "data:video/mp4" not in text and len(text) < 2_000_000
        files = page.with_name(page.stem + "_files")
        ids = [u.utterance_id for u in release.utterances(pattern=page.stem.split("-")[1])]
        assert sorted(p.name for p in files.iterdir()) == sorted(
            f"{i}.{ext}" for i in ids for ext in ("js", "mp4")
        )
        for uid in ids:
            utt = release[uid]
            assert (files / f"{uid}.mp4").read_bytes() == utt.mp4_path.read_bytes()
            script = (files / f"{uid}.js").read_text()
            found = re.fullmatch(r"corpusViewerMedia\((\".*?\"),(.*)\);\n", script, re.S)
            assert found and json.loads(found.group(1)) == uid
            media = json.loads(found.group(2))
            assert base64.b64decode(media["glb"]) == utt.path("face_glb").read_bytes()
            xyz = np.frombuffer(base64.b64decode(media["markers"]["xyz"]), dtype="<f4")
            truth = utt.markers().points_mm.astype("<f4")
            np.testing.assert_array_equal(xyz.reshape(truth.shape), truth)


def test_linked_page_without_its_files_says_so(chromium, linked_pages, tmp_path):
    alone = tmp_path / linked_pages[0].name
    shutil.copyfile(linked_pages[0], alone)
    status, _ = _status(chromium, alone, tmp_path / "profile")
    assert status["ready"] and len(status["errors"]) == 1, status
    assert "needs its _files directory beside it" in status["errors"][0]


@pytest.mark.parametrize("mode", ["embedded", "linked"])
def test_pages_load_without_console_errors_and_durations_agree(
    chromium, mode, request, sample_release, tmp_path
):
    release = open_release(sample_release)
    pages = request.getfixturevalue("pages" if mode == "embedded" else "linked_pages")
    for n, page in enumerate(pages):
        status, console = _status(chromium, page, tmp_path / f"profile{n}")
        assert status["ready"] and status["errors"] == [], status["errors"]
        assert console == [], console
        ids = [u.utterance_id for u in release.utterances(pattern=page.stem.split("-")[1])]
        assert sorted(c["id"] for c in status["checked"]) == sorted(ids)
        for checked in status["checked"]:
            utt = release[checked["id"]]
            clip = load_glb_clip(utt.path("face_glb"))
            n_frames = int(utt.n_video_frames)
            # what the browser reports for the MP4 and for the glb animation
            assert checked["video_duration_s"] == pytest.approx(
                checked["clip_duration_s"], abs=1e-4
            )
            assert checked["clip_duration_s"] == pytest.approx(clip.duration_s, abs=1e-6)
            assert clip.duration_s == pytest.approx(n_frames * 1001 / 30000, abs=1e-6)


def test_screenshot_is_not_blank(chromium, pages, tmp_path):
    from PIL import Image

    shot = Path(os.environ.get("VIEWER_SCREENSHOT", tmp_path / "viewer.png"))
    result = _run(
        chromium,
        tmp_path / "profile",
        "--virtual-time-budget=30000",
        "--window-size=1280,1000",
        f"--screenshot={shot}",
        pages[0].as_uri(),
    )
    assert result.returncode == 0 and shot.is_file(), result.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert img.shape[:2] == (1000, 1280)
    # every quarter of the page's four panels has structure, not one flat colour
    h, w = img.shape[0] // 2, img.shape[1] // 2
    for quarter in (img[60:h, :w], img[60:h, w:], img[h:, :w], img[h:, w:]):
        assert quarter.std(axis=(0, 1)).max() > 10
    # the face panel (top right) shows a lit mesh, not only the dark background
    face = img[100:h, w + 20 : -20]
    assert (face.mean(axis=2) > 120).mean() > 0.05


def test_linked_media_of_unchanged_utterances_are_linked_back(sample_release, tmp_path):
    """With a reuse directory, a second run links the media of the utterances whose
    release files are the same files, and writes those of a changed one anew; the
    pages and every _files byte are what a run without reuse writes."""
    copy = tmp_path / "release"
    shutil.copytree(sample_release, copy, copy_function=os.link)
    reuse = tmp_path / "reuse"
    kwargs = {"pattern": "full", "embed_max_mb": 0, "reuse_dir": reuse}
    (first,) = write_pages(open_release(copy), tmp_path / "first", **kwargs)
    release = open_release(copy)
    ids = [u.utterance_id for u in release.utterances(pattern="full")]
    changed = ids[1]
    glb = release[changed].path("face_glb")
    data = glb.read_bytes()
    glb.unlink()  # a new file with the same bytes: what a re-run facemap job leaves
    glb.write_bytes(data)
    (second,) = write_pages(open_release(copy), tmp_path / "second", **kwargs)
    (plain,) = write_pages(
        open_release(copy), tmp_path / "plain", pattern="full", embed_max_mb=0
    )
    assert second.read_bytes() == plain.read_bytes() == first.read_bytes()
    a, b, c = (p.with_name(p.stem + "_files") for p in (first, second, plain))
    assert sorted(os.listdir(b)) == sorted(os.listdir(c)) == sorted(os.listdir(a))
    for uid in ids:
        for ext in ("mp4", "js"):
            name = f"{uid}.{ext}"
            assert (b / name).read_bytes() == (c / name).read_bytes(), name
            same = os.stat(b / name).st_ino == os.stat(a / name).st_ino
            assert same == (uid != changed), (name, same)
