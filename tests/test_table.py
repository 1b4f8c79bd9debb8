"""jaxbrach.io.Table: one description renders markdown and CSV that agree."""

import csv

import pytest

from jaxbrach.io import Column, Table

COLS = [Column("run"), Column("peak_kinetic_J", "peak E_k (J)", ".1f", right=True),
        Column("closest_m", "closest (m)", ".4f", right=True),
        Column("grasped", cell=lambda r: "yes" if r["grasped"] else "no"),
        Column("note", missing="", csv=False), Column("wall_s", md=False)]
ROWS = [{"run": "a", "peak_kinetic_J": 21.73188, "closest_m": 0.038247, "grasped": True,
         "note": "x", "wall_s": 1.5},
        {"run": "b, c", "peak_kinetic_J": None, "closest_m": 0.6, "grasped": False,
         "note": None, "wall_s": None}]


def test_markdown_and_csv_of_one_description_agree():
    t = Table(COLS, ROWS)
    md = t.markdown().splitlines()
    assert md[0] == "| run | peak E_k (J) | closest (m) | grasped | note |"
    assert md[1] == "|---|---:|---:|---|---|"
    assert md[2] == "| a | 21.7 | 0.0382 | yes | x |"
    assert md[3] == "| b, c | — | 0.6000 | no |  |"
    got = list(csv.reader(t.to_csv().splitlines()))
    assert got[0] == ["run", "peak_kinetic_J", "closest_m", "grasped", "wall_s"]
    assert got[1] == ["a", "21.73188", "0.038247", "True", "1.5"]  # raw: full precision
    assert got[2] == ["b, c", "", "0.6", "False", ""]
    # every value both render agrees, to the markdown's declared precision
    for line, row in zip(md[2:], got[1:], strict=True):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0] == row[0]
        assert cells[2] == format(float(row[2]), ".4f")
    text = list(csv.reader(Table(COLS, ROWS, csv="text").to_csv().splitlines()))
    assert text[0] == ["run", "peak E_k (J)", "closest (m)", "grasped", "wall_s"]
    assert text[1][:4] == [c.strip() for c in md[2].strip("|").split("|")][:4]
    assert "\r" not in t.to_csv()


def test_table_refuses_a_bad_description():
    with pytest.raises(ValueError, match="duplicate"):
        Table([Column("a"), Column("a")])
    with pytest.raises(ValueError, match="csv"):
        Table(COLS, csv="markdown")


def test_a_text_table_writes_the_same_cells_twice():
    from jaxbrach.io import Table

    t = Table.text(["a", "b, with a comma"], [["1", "x"], ["2.50", "y|z"]])
    assert t.markdown_lines() == ["| a | b, with a comma |", "|---|---|", "| 1 | x |",
                                  "| 2.50 | y|z |"]
    assert t.to_csv() == 'a,"b, with a comma"\n1,x\n2.50,y|z\n'
    with pytest.raises(ValueError):
        Table.text(["a"], [["1", "2"]])  # a row longer than the headers
