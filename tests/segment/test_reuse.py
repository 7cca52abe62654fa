"""One changed cut re-cuts only its item: the others' clips are linked from the store.

Reference: the same take segmented without a store (the cut whose bytes the clip tests
check against the generator's truth). After one cut's ``tc_out`` moves one frame
earlier, the take segmented again with the store must give exactly the bytes of a plain
segment of the new plan, with the unchanged items' clips the very files of the first run
(same inode) and only the changed item cut again.
"""

from __future__ import annotations

import os
from pathlib import Path

from conftest import REPO, truth_plan_inputs
from corpus_tools.reuse import ReuseStore
from corpus_tools.segment.clips import clip_paths, segment_take
from corpus_tools.segment.plan import index_by_take, make_plan, plan_json_text
from corpus_tools.session.inventory import read_inventory

LAYOUT = REPO / "config" / "layouts" / "atr137.tsv"
PATTERN = "full"


def _plan(raw: Path, probes: list[Path], syncs: list[Path]) -> dict:
    import json

    plan = make_plan(
        raw,
        speaker="SAMPLE",
        pattern=PATTERN,
        inventory=read_inventory(REPO / "config" / "inventory.tsv"),
        probes=index_by_take(probes, "probe", ("pattern", "dv", "c3d", "dat")),
        syncs=index_by_take(syncs, "sync", ("offset_s", "drift_ppm")),
    )
    return json.loads(plan_json_text(plan))


def _moved_cut_session(src: Path, dest: Path) -> str:
    """``dest``: ``src`` hard-linked, with the first cut's tc_out one frame earlier."""
    for path in src.rglob("*"):
        if path.is_file():
            (dest / path.relative_to(src)).parent.mkdir(parents=True, exist_ok=True)
            os.link(path, dest / path.relative_to(src))
    cuts = dest / "cuts.tsv"
    lines = cuts.read_text().splitlines()
    item, take, tc_in, tc_out = lines[1].split("\t")
    frames = int(tc_out[-2:])
    assert frames > 2, "pick a cut whose tc_out frame can move back"
    lines[1] = "\t".join((item, take, tc_in, f"{tc_out[:-2]}{frames - 1:02d}"))
    cuts.unlink()  # a link to the session's table: write a new file
    cuts.write_text("\n".join(lines) + "\n")
    return item


def test_one_changed_cut_recuts_only_its_item(sample_session: Path, tmp_path: Path):
    probes, syncs = truth_plan_inputs(sample_session, PATTERN, tmp_path, LAYOUT)
    plan = _plan(sample_session / PATTERN, probes, syncs)
    take = plan["takes"][0]
    store = ReuseStore(tmp_path / "store")
    first = tmp_path / "first"
    segment_take(plan, take["take"], sample_session / PATTERN, first, reuse=store)
    assert store.reused == 0

    raw2 = tmp_path / "raw2"
    changed = _moved_cut_session(sample_session / PATTERN, raw2)
    plan2 = _plan(raw2, probes, syncs)
    take2 = next(t for t in plan2["takes"] if t["take"] == take["take"])
    assert changed in {i["item_id"] for i in take2["items"]}
    plain, again = tmp_path / "plain", tmp_path / "again"
    records = segment_take(plan2, take["take"], raw2, plain)
    store2 = ReuseStore(tmp_path / "store")
    assert segment_take(plan2, take["take"], raw2, again, reuse=store2) == records
    assert store2.reused == len(take2["items"]) - 1
    for item in take2["items"]:
        ref = clip_paths(plain, item["item_id"])
        got = clip_paths(again, item["item_id"])
        old = clip_paths(first, item["item_id"])
        for kind in ("video", "audio", "mocap"):
            assert got[kind].read_bytes() == ref[kind].read_bytes(), (item, kind)
            same_file = os.stat(got[kind]).st_ino == os.stat(old[kind]).st_ino
            assert same_file == (item["item_id"] != changed), (item["item_id"], kind)
    # the store holds one version per item: the changed item's old clips are gone
    assert len(list((tmp_path / "store" / "video").iterdir())) == len(take2["items"])
