"""The figures quoted in docs/ come from a current run: the simulation table of
docs/simulation.md is what ``morpho sim table`` prints now, and the prose quotes its gap row."""
import re
from pathlib import Path

import pytest

from morpho_sim.scenarios import figures_table

DOC = Path(__file__).resolve().parents[1] / "docs" / "simulation.md"
BLOCK = re.compile(r"<!-- morpho sim table -->\n(.*?)\n<!-- end morpho sim table -->", re.S)


def _doc_table() -> str:
    m = BLOCK.search(DOC.read_text())
    assert m, f"{DOC} has no <!-- morpho sim table --> block"
    return m.group(1).strip()


def _gap_row(table: str) -> list[str]:
    row = next(line for line in table.splitlines() if line.startswith("| gap "))
    return [c.strip() for c in row.strip("|").split("|")]


@pytest.mark.slow
def test_simulation_table_is_a_current_run():
    now = figures_table(seed=0)
    assert _doc_table() == now, ("docs/simulation.md's table is not what `morpho sim table` prints now; "
                                 "paste its output between the markers:\n" + now)


def test_the_gap_prose_quotes_the_table():
    cells = _gap_row(_doc_table())            # scenario, alphas, rmse_xy, rmse_z, max err, ..., clearance
    text = DOC.read_text()
    m = re.search(r"rmse_xy ([\d.]+ mm), max error ([\d.]+ mm), min clearance of the rotor discs to the "
                  r"walls ([\d.]+ mm)", text)
    assert m, "the gap paragraph no longer quotes rmse_xy / max error / min clearance"
    assert [m.group(1), m.group(2), m.group(3)] == [cells[2], cells[4], cells[8]]
    m = re.search(r"The ideal vehicle: ([\d.]+ mm), ([\d.]+ mm),\s+([\d.]+ mm)", text)
    assert m and [m.group(1), m.group(2), m.group(3)] == [cells[2], cells[4], cells[8]]
