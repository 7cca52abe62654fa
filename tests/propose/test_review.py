"""``review-cuts``: the reviewed list is a valid cut list; the table puts flags first."""

from __future__ import annotations

from corpus_tools.cli import main
from corpus_tools.propose.review import review_rows
from corpus_tools.propose.table import ProposedCut, write_proposed
from corpus_tools.session.cutlist import read_cuts

ROWS = [
    ProposedCut("a01", "t1", "01:00:01;00", "01:00:04;00", 1.2, 3.8, 0.95, ("retake",)),
    ProposedCut("w001", "t1", "01:00:05;00", "01:00:06;00", 5.1, 5.8, 0.98, ()),
    ProposedCut("w003", "t1", None, None, None, None, 0.9, ("skipped",)),
    ProposedCut("s001", "t1", "01:00:07;00", "01:00:07;20", 7.1, 7.5, 0.6, ()),
]


def test_reviewed_list_is_a_cut_list_with_comments(tmp_path, capsys):
    proposed = tmp_path / "t1.cuts.proposed.tsv"
    write_proposed(proposed, ROWS)
    out = tmp_path / "cuts" / "SPK" / "full.tsv"
    assert main(["review-cuts", str(proposed), "--out", str(out)]) == 0
    cuts = read_cuts(out)
    assert [(c.item_id, c.tc_in, c.tc_out) for c in cuts] == [
        (r.item_id, r.tc_in, r.tc_out) for r in ROWS if r.tc_in
    ]
    lines = out.read_text().splitlines()
    a01 = lines.index("a01\tt1\t01:00:01;00\t01:00:04;00")
    assert lines[a01 - 1].startswith("# a01: read more than once")
    assert any(line.startswith("# w003 (t1): no reading found") for line in lines)
    s001 = next(i for i, line in enumerate(lines) if line.startswith("s001\t"))
    assert lines[s001 - 1] == "# s001: confidence 0.60"
    assert "w001" not in lines[lines.index("w001\tt1\t01:00:05;00\t01:00:06;00") - 1]
    # an existing list is never overwritten without --force
    before = out.read_text()
    assert main(["review-cuts", str(proposed), "--out", str(out)]) == 2
    assert "never overwritten" in capsys.readouterr().err and out.read_text() == before
    assert main(["review-cuts", str(proposed), "--out", str(out), "--force"]) == 0


def test_review_order_flags_then_confidence(tmp_path):
    order = [r.item_id for r in review_rows(ROWS)]
    assert order == ["w003", "a01", "s001", "w001"]
    html = tmp_path / "review.html"
    write_proposed(tmp_path / "p.tsv", ROWS)
    assert main(["review-cuts", str(tmp_path / "p.tsv"), "--html", str(html)]) == 0
    text = html.read_text()
    assert text.index(">w003<") < text.index(">a01<") < text.index(">s001<")
    assert text.count('class="flag"') == 2


def test_merge_cuts_keeps_each_takes_rows(tmp_path, capsys):
    """Each take's rows from its own table; an item cut in two takes is refused."""
    a = tmp_path / "reviewed.tsv"
    a.write_text(
        "# a comment\nitem_id\ttake\ttc_in\ttc_out\n"
        "a01\tt1\t01:00:01;00\t01:00:02;00\nw001\tt2\t01:00:09;00\t01:00:10;00\n"
    )
    b = tmp_path / "t2.cuts.tsv"
    b.write_text("item_id\ttake\ttc_in\ttc_out\nw002\tt2\t01:00:05;00\t01:00:06;00\n")
    out = tmp_path / "cuts.tsv"
    assert (
        main(
            ["merge-cuts", "--source", f"t1={a}", "--source", f"t2={b}", "--out", str(out)]
        )
        == 0
    )
    assert [(c.item_id, c.take) for c in read_cuts(out)] == [("a01", "t1"), ("w002", "t2")]
    b.write_text("item_id\ttake\ttc_in\ttc_out\na01\tt2\t01:00:05;00\t01:00:06;00\n")
    assert (
        main(
            ["merge-cuts", "--source", f"t1={a}", "--source", f"t2={b}", "--out", str(out)]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "item a01 is cut in take t2 and in take t1" in err and str(b) in err
