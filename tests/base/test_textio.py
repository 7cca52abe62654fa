"""Tables as spreadsheets and editors save them: BOM, CRLF, spaces; else file:line, col."""

from __future__ import annotations

import pytest

from corpus_tools.errors import CorpusError
from corpus_tools.textio import read_marker_rows, read_tsv

ROWS = [("a01", "w001"), ("full_t1", "full_t2")]


def _table(bom: bool, eol: str, spaces: bool) -> bytes:
    pad = "  " if spaces else ""
    lines = [f"item_id{pad}\ttake", f"a01{pad}\t{pad}full_t1", "", f"w001\tfull_t2{pad}"]
    return (b"\xef\xbb\xbf" if bom else b"") + (eol.join(lines) + eol).encode()


@pytest.mark.parametrize("bom", [False, True])
@pytest.mark.parametrize("eol", ["\n", "\r\n"])
@pytest.mark.parametrize("spaces", [False, True])
def test_bom_crlf_and_spaces_read_the_same(tmp_path, bom, eol, spaces):
    path = tmp_path / "cuts.tsv"
    path.write_bytes(_table(bom, eol, spaces))
    rows = read_tsv(path, ("item_id", "take"))
    assert [(r["item_id"], r["take"]) for r in rows] == [
        ("a01", "full_t1"),
        ("w001", "full_t2"),
    ]
    # lines as an editor counts them: the blank line 3 counts
    assert [r["_line"] for r in rows] == ["2", "4"]


@pytest.mark.parametrize(
    ("data", "where", "what"),
    [
        (b"item_id\ttake\n\n\na01\tt1\textra\n", "line 4, column 3", "3 fields"),
        (b"item_id\ttake\n# note\na01\n", "line 3, column 2", "1 fields"),
        (b"item_id\ttake\na01\tt\xe91\n", "line 2, column 6", "not UTF-8"),
        (b"\xef\xbb\xbfitem_id\ttake\r\n\r\nw\xff01\tt1\r\n", "line 3, column 2", "0xff"),
        (b"item_id\ttake\ra01\tt1\r", "line 1, column 13", "carriage return"),
        (b"item_id\ttake\na01\x00\tt1\n", "line 2, column 4", "NUL"),
        (b"item\ttake\na01\tt1\n", "line 1", "missing column(s) item_id"),
        (b"\n\n", None, "empty table"),
    ],
)
def test_bad_tables_name_file_line_and_column(tmp_path, data, where, what):
    path = tmp_path / "cuts.tsv"
    path.write_bytes(data)
    with pytest.raises(CorpusError) as info:
        read_tsv(path, ("item_id", "take"))
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert what in message
    if where:
        assert f": {where}: " in message


@pytest.mark.parametrize(
    ("data", "where"),
    [
        (b"item_id\ttake\tnote\na01\tt1\tx\n", "line 1"),
        # the header's own line after comments; no rows needed to see the header
        (b"# session 1\n\nitem_id\tnote\ttake\n", "line 3"),
    ],
)
def test_an_exact_table_refuses_other_columns_on_the_header_line(tmp_path, data, where):
    path = tmp_path / "script.tsv"
    path.write_bytes(data)
    read_tsv(path, ("item_id", "take"))  # other columns are fine when not exact
    with pytest.raises(CorpusError) as info:
        read_tsv(path, ("item_id", "take"), exact="script")
    assert str(info.value) == (
        f"{path}: {where}: unexpected column(s) note; the script has exactly item_id, take"
    )


def test_directory_and_missing_file_are_refused(tmp_path):
    with pytest.raises(CorpusError, match="is a directory"):
        read_tsv(tmp_path, ("item_id",))
    with pytest.raises(CorpusError, match="file not found"):
        read_tsv(tmp_path / "none.tsv", ("item_id",))


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("\t1\t2\t3", r"line 3: empty marker name"),
        ("jaw\t1\t2\t3", r"line 3: marker 'jaw' listed twice \(first on line 2\)"),
        ("chin\t1\tx\t3", r"line 3: marker 'chin': template position is not numeric"),
        ("chin\t1\tnan\t3", r"line 3: marker 'chin': template position is not finite"),
        ("chin\t1\t2\tinf", r"line 3: marker 'chin': template position is not finite"),
    ],
)
def test_marker_rows_refuse_names_and_points_with_the_line(tmp_path, line, message):
    path = tmp_path / "layout.tsv"
    path.write_text(f"name\tx_mm\ty_mm\tz_mm\njaw\t0.5\t-60\t47\n{line}\n", "utf-8")
    with pytest.raises(CorpusError, match=message):
        read_marker_rows(path, ("name", "x_mm"), "name", "template position")
    path.write_text("name\tx_mm\ty_mm\tz_mm\njaw\t0.5\t-60\t47\n", "utf-8")
    ((row, name, xyz),) = read_marker_rows(path, ("name",), "name")
    assert (name, xyz, row["_line"]) == ("jaw", (0.5, -60.0, 47.0), "2")
