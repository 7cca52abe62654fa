"""The committed configuration tables: inventory and marker layout."""

from collections import Counter

import pytest
import yaml

from corpus_tools.errors import CorpusError
from corpus_tools.session.inventory import read_inventory
from corpus_tools.session.layout import read_layout


@pytest.fixture(scope="module")
def layout(repo_root):
    return read_layout(repo_root / "config/layouts/atr137.tsv")


def test_inventory_has_the_875_atr_items(repo_root):
    items = read_inventory(repo_root / "config/inventory.tsv")
    assert len(items) == 875
    counts = Counter(i.category for i in items.values())
    assert counts == {"sentence": 503, "word": 216, "syllable": 101, "digit_alpha": 55}
    for subset in "abcdefghi":
        assert {f"{subset}{k:02d}" for k in range(1, 51)} <= set(items)
    assert f"{subset}51" not in items
    assert {f"j{k:02d}" for k in range(1, 54)} <= set(items)
    assert {f"da{k:02d}" for k in range(1, 56)} <= set(items)
    assert items["d01"].category == "sentence"
    assert items["da01"].category == "digit_alpha"
    assert {f"w{k:03d}" for k in range(1, 217)} <= set(items)
    assert {f"s{k:03d}" for k in range(1, 102)} <= set(items)


def test_layout_regions_and_roles(layout):
    assert len(layout.markers) == 137
    assert Counter(m.region for m in layout.markers) == {
        "eyebrow": 17,
        "eye": 17,
        "nose": 7,
        "lip": 17,
        "cheek": 36,
        "contour": 15,
        "jaw": 10,
        "neck": 14,
        "forehead": 4,
    }
    roles = Counter(m.role for m in layout.markers)
    assert roles["head_ref"] == 8 and roles["neck_ref"] == 4
    head_refs = [m for m in layout.markers if m.role == "head_ref"]
    assert Counter(m.region for m in head_refs) == {"forehead": 4, "contour": 2, "nose": 2}
    assert all(m.region == "neck" for m in layout.markers if m.role == "neck_ref")


def test_pattern_membership(layout):
    assert len(layout.for_pattern("full").markers) == 137
    half = layout.for_pattern("half")
    assert len(half.markers) == 78
    # one side plus the midline plus every head and neck reference
    assert {m.side for m in half.markers if m.role in ("face", "neck")} == {"l", "m"}
    assert set(layout.names_with_role("head_ref")) <= set(half.names)
    forehead = layout.for_pattern("forehead")
    assert {m.region for m in forehead.markers} == {"forehead"}
    assert len(forehead.markers) == 4


def test_template_head_frame(layout):
    # origin at the temple midpoint, +x to the speaker's left, +z forward
    t = dict(zip(layout.names, layout.template(), strict=True))
    mid = (t["contour_l_temple"] + t["contour_r_temple"]) / 2
    assert abs(mid).max() < 1e-9
    assert t["contour_l_temple"][0] > 0
    assert t["nose_tip"][2] > t["contour_l_temple"][2] + 40
    assert t["forehead_l_1"][1] > t["lip_upper_mid"][1] > t["lip_lower_mid"][1]


def test_layout_errors_name_file_and_line(tmp_path, repo_root):
    text = (repo_root / "config/layouts/atr137.tsv").read_text().splitlines()
    bad = [*text[:5], text[5].replace("\tface\t", "\tfase\t"), *text[6:]]
    path = tmp_path / "bad.tsv"
    path.write_text("\n".join(bad) + "\n")
    with pytest.raises(CorpusError, match=r"bad.tsv: line 6: .*role 'fase'"):
        read_layout(path)


def test_config_files_parse(repo_root):
    config = yaml.safe_load((repo_root / "config/config.yaml").read_text())
    assert config["corpus"]["version"] == "0.1.0"
    for speaker in config["speakers"]:
        spk = yaml.safe_load((repo_root / f"config/speakers/{speaker}.yaml").read_text())
        assert spk["id"] == speaker


def test_words_outside_their_set_are_refused_with_the_line(repo_root, tmp_path):
    """A category, a region or a pattern outside the fixed set: one CorpusError line
    naming the file, the table line and the allowed words."""
    inventory = tmp_path / "inventory.tsv"
    inventory.write_text("item_id\tcategory\tsubset\nw001\tpoem\tA\n", encoding="utf-8")
    with pytest.raises(CorpusError, match=r"inventory\.tsv: line 2: item 'w001': category"):
        read_inventory(inventory)
    lines = (repo_root / "config/layouts/atr137.tsv").read_text(encoding="utf-8")
    lines = lines.splitlines()
    header = lines[0].split("\t")
    fields = lines[1].split("\t")
    fields[header.index("region")] = "elbow"
    bad = tmp_path / "layout.tsv"
    bad.write_text("\n".join([lines[0], "\t".join(fields), *lines[2:]]) + "\n")
    with pytest.raises(CorpusError, match=r"line 2: marker '.+': region 'elbow' is not"):
        read_layout(bad)
    with pytest.raises(CorpusError, match="pattern 'half_face' is not one of"):
        read_layout(repo_root / "config/layouts/atr137.tsv").for_pattern("half_face")
