"""docs/examples/quickstart.ipynb runs top to bottom in a fresh kernel, as a reader runs it:
its run goes under the kernel's working directory, and its outputs hold the fitness plot,
the film strip and the video of that run."""

import base64
import importlib.util
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import require_gl, require_tool
from PIL import Image

import skelevo
from skelevo.record import RunRecord
from skelevo.render import frame_size

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "examples" / "quickstart.ipynb"
BEST_RED = (0xD8, 0x1A, 0x14)  # the colour the notebook draws the best Psi in
VIDEO_WIDTH = 480  # px, as the notebook renders it


def _code_cells(notebook: dict) -> list[dict]:
    return [cell for cell in notebook["cells"] if cell["cell_type"] == "code"]


def test_the_notebook_is_stored_without_outputs():
    cells = _code_cells(json.loads(NOTEBOOK.read_text()))
    assert cells
    for cell in cells:
        assert cell["outputs"] == [] and cell["execution_count"] is None, cell["id"]


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """The notebook executed by nbclient in a temporary working directory: (that
    directory, the executed cells by id)."""
    jupyter = all(importlib.util.find_spec(name) for name in ("nbclient", "nbformat", "ipykernel"))
    require_tool("a Jupyter kernel", jupyter, "pip install -e '.[test]' (nbclient, nbformat, ipykernel)")
    require_gl()
    import nbclient
    import nbformat

    work = tmp_path_factory.mktemp("notebook")
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    with pytest.MonkeyPatch.context() as env:
        # The kernel imports the skelevo under test (PYTHONPATH=src would be relative to
        # the repository, not to the kernel's working directory).
        env.setenv("PYTHONPATH", str(Path(skelevo.__file__).resolve().parents[1]))
        env.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend puts plots in the outputs
        client = nbclient.NotebookClient(notebook, timeout=600, resources={"metadata": {"path": str(work)}})
        client.execute()  # raises CellExecutionError, with the cell and its traceback, on any error
    return work, {cell.id: cell for cell in notebook.cells}


@pytest.fixture(scope="module")
def record(executed):
    work, _ = executed
    return RunRecord.load(work / "runs" / "quickstart")


def _outputs(cell, mime: str) -> list:
    return [output["data"][mime] for output in cell.outputs if mime in output.get("data", {})]


def _stdout(cell) -> str:
    return "".join(output["text"] for output in cell.outputs if output.get("name") == "stdout")


def test_the_notebook_reports_the_run_it_made_in_its_working_directory(executed, record):
    work, cells = executed
    assert sorted(path.name for path in work.iterdir()) == ["runs"]  # nothing else written there
    printed = _stdout(cells["run"])
    summary = f"success: {record.success} after {record.iterations} iterations, {record.evaluations} evaluations"
    assert summary in printed
    assert printed.count("iteration ") == record.iterations  # on_iteration saw every row
    assert f"best: skeleton {record.best.number}," in printed


def test_the_fitness_plot_is_drawn_into_the_output(executed):
    _, cells = executed
    (png,) = _outputs(cells["fitness-plot"], "image/png")
    picture = np.asarray(Image.open(io.BytesIO(base64.b64decode(png))).convert("RGB")).astype(int)
    assert picture.shape[0] > 150 and picture.shape[1] > 300
    near_red = (np.abs(picture - BEST_RED).sum(axis=2) < 60).sum()
    assert near_red > 200  # the best-Psi line and its markers, not an empty frame


def test_the_film_strip_shown_is_the_runs_one_row_per_iteration(executed, record):
    _, cells = executed
    (png,) = _outputs(cells["filmstrip"], "image/png")
    strip = base64.b64decode(png)
    assert strip == (record.directory / "filmstrip.png").read_bytes()
    width, height = frame_size(VIDEO_WIDTH, record.population)
    assert Image.open(io.BytesIO(strip)).size == (width, height * record.iterations)


def test_the_video_of_the_run_is_embedded_in_the_output(executed, record):
    _, cells = executed
    (page,) = _outputs(cells["motion"], "text/html")
    assert "<video" in page and "controls" in page
    embedded = re.search(r'src="data:video/mp4;base64,([A-Za-z0-9+/=\s]+)"', page)
    assert embedded, page[:200]
    assert base64.b64decode(embedded.group(1)) == (record.directory / "run.mp4").read_bytes()
