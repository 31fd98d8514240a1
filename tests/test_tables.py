"""Tables 2-9: verbatim data, the printed defects, the interpreted view and its options."""
import csv
from pathlib import Path

import numpy as np
import pytest

from afcjax.paper import table_defects, tables
from afcjax.validation import ParameterError

PAPER = Path(__file__).resolve().parent / "data" / "paper_tables.md"  # the print's table lines, verbatim


def _cell(n, row, column):
    """Printed cell by 0-based row and column position."""
    return tables.load_table(n).iat[row, column]


@pytest.mark.parametrize(
    "n, row, column, printed",
    [
        (2, 1, 1, "9.7×10^4 N/m"),
        (2, 2, 2, "0.0035×10^4 N·s/m"),
        (2, 0, 1, "0.39 GPa"),
        (3, 0, 4, "48"),
        (4, 0, 0, "0.02"),
        (5, 0, 1, "0.7000"),
        (5, 6, 1, "6.0580"),
        (5, 10, 1, "Stop"),
        (5, 10, 2, "37"),
        (6, 5, 2, "24"),
        (6, 10, 2, "21"),
        (7, 3, 5, "37"),
        (7, 2, 1, "0.26"),
        (8, 1, 1, "7.5620"),
        (9, 2, 1, "0.25"),
        (9, 7, 2, "35"),
    ],
)
def test_printed_cells_verbatim(n, row, column, printed):
    assert _cell(n, row, column) == printed


def test_printed_headers():
    assert list(tables.load_table(5).columns) == ["i", "k_i ($\\times 10^5$ N/m)", "j_i"]
    assert list(tables.load_table(7).columns) == ["i", "W_{gi} (m)", "P_i"] * 2
    assert list(tables.load_table(2).columns) == ["", "Semi-PV", "Poplar particle board"]
    assert tables.load_table(5).iat[10, 0] == ""  # the Stop row has no i


def test_every_cell_and_title_matches_the_paper_extraction():
    lines = PAPER.read_text(encoding="utf-8").split("\n")
    for n in tables.TABLE_NUMBERS:
        at = next(k for k, line in enumerate(lines) if line.startswith(f"TABLE {n}:"))
        assert lines[at] == tables.TITLES[n]
        rows = [line.split("\t") for line in lines[at + 1 :] if line.strip()]
        rows = rows[: next(k for k, r in enumerate(rows) if len(r) == 1)]
        frame = tables.load_table(n)
        assert [list(frame.columns)] + frame.values.tolist() == rows, n


def test_interpreted_values_in_si_units():
    t2 = tables.interpret(2)
    assert t2.loc["semirigid PVC mat", "stiffness"] == 9.7e4
    assert t2.loc["semirigid PVC mat", "damping"] == 115.0
    assert t2.loc["poplar particle board", "elastic_modulus"] == 2.75e9
    assert tables.interpret(3)["stiffness"].tolist() == [3e4, 6e4, 12e4, 24e4, 48e4]
    assert tables.interpret(4)["damping"].tolist() == [200.0, 800.0, 3200.0, 12800.0, 51200.0]
    t5 = tables.interpret(5)
    assert t5["stiffness"].iloc[0] == 7e4 and t5["stiffness"].iloc[6] == 6.058e5
    assert t5["start_step"].tolist() == [1, 2, 8, 11, 14, 19, 33, 41, 45, 51]
    assert t5.attrs["stop"] == 37 and t5.attrs["changes"] == []
    assert tables.interpret(8)["damping"].max() == 7.562e5
    t7 = tables.interpret(7)
    assert t7["i"].tolist() == list(range(1, 9))
    assert t7["step"].tolist() == [5, 9, 14, 19, 24, 28, 33, 37]
    assert t7["width"].tolist() == [0.21, 0.20, 0.26, 0.24] * 2


@pytest.mark.parametrize("n", [6, 8])
def test_damping_unit_changes_damping_tables_by_exactly_100(n):
    printed = tables.interpret(n)["damping"].to_numpy()
    slip = tables.interpret(n, damping_unit="slip")
    np.testing.assert_allclose(printed, 100.0 * slip["damping"].to_numpy(), rtol=1e-14)
    assert any("1e3" in change for change in slip.attrs["changes"])
    assert tables.interpret(5, damping_unit="slip").equals(tables.interpret(5))


def test_order_resolves_table6_start_steps():
    ordered = tables.interpret(6)
    assert ordered["start_step"].tolist() == [1, 2, 5, 8, 9, 11, 14, 17, 20, 24]
    assert ordered["i"].tolist() == [1, 2, 3, 4, 5, 7, 8, 9, 10, 6]
    assert ordered.attrs["stop"] == 21
    dropped = tables.interpret(6, order="drop")
    assert 6 not in dropped["i"].tolist() and len(dropped) == 9
    assert "[6]" in dropped.attrs["changes"][0]


def test_anomaly_report_lists_the_known_defects():
    found = {(a.tables[0], a.kind): a for a in table_defects.anomalies()}
    assert found[(5, "start_after_stop")].rows == (8, 9, 10)
    assert found[(6, "start_steps_not_ascending")].rows == (6,)
    assert found[(6, "start_after_stop")].rows == (6,)
    assert found[(8, "start_after_stop")].rows == (8, 9, 10)
    assert found[(6, "copied_values")].rows == (7, 8, 9, 10) and found[(6, "copied_values")].tables == (6, 5)
    assert found[(8, "duplicate_title")].tables == (8, 6)
    for n in (6, 8):
        assert "times Table 4's largest" in found[(n, "damping_scale")].message
    assert "14.8 times" in found[(8, "damping_scale")].message
    assert found[(7, "width_outside_text_range")].rows == (3, 7)
    assert found[(5, "outside_table_3")].rows == (7, 8)
    assert {(2, "typo"), (7, "repeated_series"), (7, "pothole_at_stop")} <= set(found)
    assert not any(a.kind == "width_outside_text_range" for a in table_defects.anomalies(9))
    text = table_defects.report(6)
    assert "Stop 21" in text and "not ascending" in text and "Table 5" in text


def _write(path, rows):
    with open(path, "w", newline="", encoding="utf-8") as f:
        csv.writer(f).writerows(rows)
    return path


def test_missing_column_names_the_table_and_column(tmp_path):
    printed = tables.load_table(5)
    bad = _write(tmp_path / "t5.csv", [["i", printed.columns[1]]] + printed.iloc[:, :2].values.tolist())
    for call in (lambda: tables.load_table(5, bad), lambda: tables.interpret(5, source=bad),
                 lambda: tables.load_table(5, printed.drop(columns="j_i"))):
        with pytest.raises(ParameterError, match=r"table 5 .*missing column 'j_i'"):
            call()


def test_user_table_is_interpreted_like_the_print(tmp_path):
    path = _write(tmp_path / "t9.csv", [["i", "W_{gi} (m)", "P_i"], ["1", "0.22", "6"], ["2", "0.19", "12"]])
    frame = tables.interpret(9, source=path)
    assert frame["step"].tolist() == [6, 12] and frame["width"].tolist() == [0.22, 0.19]


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: tables.load_table(10), "table number"),
        (lambda: tables.interpret(6, damping_unit="si"), "damping_unit"),
        (lambda: tables.interpret(6, order="keep"), "order"),
        (lambda: tables.interpret(5, source=tables.load_table(5).replace("4.7000", "4,7")),
         r"table 5, column 'k_i .*row 2: must be a finite number"),
        (lambda: tables.interpret(5, source=tables.load_table(5).replace({"j_i": {"8": "8.5"}})),
         r"column 'j_i', row 3: must be an integer"),
        (lambda: tables.interpret(5, source=tables.load_table(5).replace({"j_i": {"8": "2"}})), "same step j_i = 2"),
    ],
)
def test_bad_tables_and_options_are_named(call, match):
    with pytest.raises(ParameterError, match=match):
        call()
