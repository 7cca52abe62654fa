"""The viewer page in headless Chromium (Debian's package), on the sample release.

Each page is loaded with ``#check-all`` (the page loads every utterance once and writes
a JSON summary into ``#status``); the test reads it from ``--dump-dom``, reads the
console lines Chromium logs to stderr, and takes a screenshot. Chromium comes from
Debian (``apt-get install -y chromium``, done by ``.ci/run``); without it the test
fails in CI and is skipped elsewhere with that instruction.
"""

from __future__ import annotations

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
    return written


def test_pages_load_without_console_errors_and_durations_agree(
    chromium, pages, sample_release, tmp_path
):
    release = open_release(sample_release)
    for n, page in enumerate(pages):
        result = _run(
            chromium,
            tmp_path / f"profile{n}",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=30000",
            "--dump-dom",
            page.as_uri() + "#check-all",
        )
        assert result.returncode == 0, result.stderr[-2000:]
        found = re.search(r'<pre id="status">(.*?)</pre>', result.stdout, re.S)
        assert found, "the page wrote no status"
        status = json.loads(html.unescape(found.group(1)))
        assert status["ready"] and status["errors"] == [], status["errors"]
        console = [
            line
            for line in result.stderr.splitlines()
            if ":CONSOLE" in line and not DRIVER_NOTE.search(line)
        ]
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
