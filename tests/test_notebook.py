"""``examples/getting_started.ipynb``: stored without outputs, and runs top to bottom in a
fresh kernel with the results it promises."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "getting_started.ipynb"


def test_outputs_are_stripped() -> None:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    dirty = [i for i, cell in enumerate(nb.cells) if cell.cell_type == "code"
             and (cell.outputs or cell.execution_count is not None)]
    assert dirty == [], (f"cells {dirty} of {NOTEBOOK.name} hold outputs: clear them "
                         "(jupyter nbconvert --clear-output --inplace)")
    assert "widgets" not in nb.metadata


@pytest.fixture(scope="module")
def executed(tmp_path_factory: pytest.TempPathFactory):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    folder = tmp_path_factory.mktemp("notebook")
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(folder)}})
    client.execute()                         # a fresh kernel; raises on a failing cell
    return nb


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def test_runs_in_a_fresh_kernel(executed) -> None:
    code = [c for c in executed.cells if c.cell_type == "code"]
    assert all(c.execution_count is not None for c in code)
    text = "\n".join(_text(c) for c in code)
    assert "delta_mon = [[-1 -1]]" in text
    learned = float(re.search(r"learned policy: model (-?\d+\.\d+)", text).group(1))
    lqr = float(re.search(r"saturated LQR score: (-?\d+\.\d+)", text).group(1))
    # better than u = 0 (about -500.2 on the paper's grid), not better than the optimum
    # the saturated LQR is on this linear model (within the score's 0.1 truncation)
    assert -490.0 < learned <= lqr + 0.2
    assert "lqrl_policy.c" in text


def test_live_curve_is_one_image_updated_in_place(executed) -> None:
    live = next(c for c in executed.cells if c.cell_type == "code" and "LiveCurve(" in c.source)
    images = [o for o in live.outputs if o.output_type == "display_data"
              and "image/png" in o.get("data", {})]
    assert len(images) == 1
