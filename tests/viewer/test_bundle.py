"""The committed three.js bundle is the one the pinned npm packages make."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil

import pytest

from conftest import REPO

ASSETS = REPO / "corpus_tools" / "viewer" / "assets"
LOCK = REPO / "tools" / "viewer_bundle" / "package-lock.json"


def _tool():
    spec = importlib.util.spec_from_file_location(
        "build_viewer_bundle", REPO / "tools" / "build_viewer_bundle.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_bundle_matches_its_record_and_the_lock():
    record = json.loads((ASSETS / "bundle.json").read_text())
    bundle = (ASSETS / record["bundle"]).read_bytes()
    assert hashlib.sha256(bundle).hexdigest() == record["sha256"]
    lock = json.loads(LOCK.read_text())["packages"]
    package = json.loads((LOCK.parent / "package.json").read_text())
    for name, pinned in record["packages"].items():
        entry = lock[f"node_modules/{name}"]
        assert (entry["version"], entry["integrity"]) == (
            pinned["version"],
            pinned["integrity"],
        ), name
        assert package["devDependencies"][name] == pinned["version"]  # exact pins
    assert record["packages"] == _tool().lock_entries(LOCK)
    assert "three/build/three.module.js" in bundle.decode("utf-8")  # licence kept


def test_page_embeds_the_bundle_byte_for_byte():
    from corpus_tools.viewer.page import page_html

    text = page_html("t", [])
    bundle = (ASSETS / "three-gltf.min.js").read_text("utf-8")
    assert bundle.replace("</script", "<\\/script") in text
    assert "src=" not in text.replace("o.src", "")  # nothing loaded from elsewhere
    assert "http://" not in text.split("<script>")[0]


@pytest.mark.slow
def test_bundle_rebuilds_from_the_pinned_packages(tmp_path):
    """``npm ci`` of the lock and esbuild give the committed bytes again."""
    if shutil.which("npm") is None:
        if os.environ.get("CI"):
            pytest.fail("npm is needed to rebuild the viewer bundle (apt-get install npm)")
        pytest.skip("npm not installed: the rebuild check runs in CI")
    work = tmp_path / "pkg"
    shutil.copytree(LOCK.parent, work, ignore=shutil.ignore_patterns("node_modules"))
    tool = _tool()
    tool.PACKAGE_DIR = work
    bundle = tool.build(tmp_path / "out", install=True)
    assert bundle.read_bytes() == (ASSETS / "three-gltf.min.js").read_bytes()
