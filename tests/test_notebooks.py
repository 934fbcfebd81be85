"""The notebooks are kept without outputs, say at their top what they show and how
long they take at each size, and are linked from the README. They are executed by `make test`
(pytest --nbmake notebooks)."""
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_the_four_notebooks_exist():
    assert [p.name for p in NOTEBOOKS] == ["01_faraday_quickstart.ipynb", "02_frequency_sweep.ipynb",
                                           "03_calibrate_surface_tension.ipynb", "04_speed_vs_accuracy.ipynb"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_stripped_and_states_what_and_how_long(path):
    nb = json.loads(path.read_text())
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            assert cell.get("outputs") == [] and cell.get("execution_count") is None, "outputs must be stripped"
    top = "".join(nb["cells"][0]["source"])
    assert nb["cells"][0]["cell_type"] == "markdown" and "What this shows" in top
    assert "| size |" in top and "time" in top
    assert path.name in (ROOT / "README.md").read_text()
