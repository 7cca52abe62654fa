"""``corpus-tools propose-cuts``: its outputs on a sample take, bad input refused."""

from __future__ import annotations

import json

import pytest

from conftest import truth_plan_inputs
from corpus_tools.cli import main
from corpus_tools.propose.table import PROPOSED_COLUMNS, read_proposed
from corpus_tools.session.cutlist import read_cuts


def _args(raw, script, probe, sync, out, repo_root, take="full_t1"):
    return [
        "propose-cuts",
        "--take", take,
        "--pattern", "full",
        "--raw-dir", str(raw),
        "--script", str(script),
        "--inventory", str(repo_root / "config/inventory.tsv"),
        "--layout", str(repo_root / "config/layouts/atr137.tsv"),
        "--probe", str(probe),
        "--sync", str(sync),
        "--out", str(out),
    ]  # fmt: skip


@pytest.fixture(scope="module")
def full_inputs(sample_session, repo_root, tmp_path_factory):
    work = tmp_path_factory.mktemp("propose-cmd")
    probes, syncs = truth_plan_inputs(
        sample_session, "full", work, repo_root / "config/layouts/atr137.tsv"
    )
    return sample_session / "full", probes[0], syncs[0], work


def test_writes_table_and_figure(full_inputs, repo_root, capsys):
    """The table has the documented columns, its cut rows are cuts.tsv rows, the
    figure is a PNG."""
    raw, probe, sync, work = full_inputs
    out, fig = work / "full_t1.cuts.proposed.tsv", work / "full_t1.png"
    args = _args(raw, raw / "script.tsv", probe, sync, out, repo_root)
    assert main([*args, "--figure", str(fig)]) == 0
    assert out.read_text().splitlines()[0].split("\t") == list(PROPOSED_COLUMNS)
    rows = read_proposed(out)
    script_items = [
        line.split("\t")[1]
        for line in (raw / "script.tsv").read_text().splitlines()[1:]
        if line.startswith("full_t1\t")
    ]
    assert [r.item_id for r in rows] == list(dict.fromkeys(script_items))
    cuts = work / "cuts.tsv"
    cuts.write_text(
        "item_id\ttake\ttc_in\ttc_out\n"
        + "".join(
            f"{r.item_id}\t{r.take}\t{r.tc_in}\t{r.tc_out}\n" for r in rows if r.tc_in
        )
    )
    assert len(read_cuts(cuts)) == sum(r.tc_in is not None for r in rows)
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "take full_t1:" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("row", "expected"),
    [
        ("full_t9\ta01", "line 3, item a01: take 'full_t9' is not in takes.tsv"),
        ("full_t1\tw999", "line 3, item w999: unknown item id 'w999'"),
        ("full_t1\tW-1", "line 3, item W-1: item id 'W-1' is not an inventory id"),
    ],
)
def test_bad_script_row_is_one_line(full_inputs, repo_root, capsys, row, expected):
    """A script row naming an unknown take or item: exit 2, one line naming file+line."""
    raw, probe, sync, work = full_inputs
    script = work / "script.tsv"
    script.write_text(f"take\titem_id\nfull_t1\ta01\n{row}\n")
    rc = main(_args(raw, script, probe, sync, work / "x.tsv", repo_root))
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and str(script) in err and expected in err, err
    assert not (work / "x.tsv").exists()


def test_bad_roll_refused(full_inputs, repo_root, capsys):
    raw, probe, sync, work = full_inputs
    args = _args(raw, raw / "script.tsv", probe, sync, work / "y.tsv", repo_root)
    assert main([*args, "--pre-roll-s", "-1"]) == 2
    assert "--pre-roll-s must be within 0-5 s" in capsys.readouterr().err
    assert json.loads(sync.read_text())["take"] == "full_t1"
