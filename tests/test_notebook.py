"""notebooks/explore.ipynb runs headless from top to bottom and draws its pictures.

The notebook is executed with nbclient in a kernel of this interpreter (a kernelspec written to
a temporary folder on ``JUPYTER_PATH``, so whatever ``python3`` kernel a machine has does not
matter), with its ``parameters`` cell overridden to a few hypotheses and frames (about a minute
on 2 CPU cores, most of it compiling: the keypoint fit, the step, the notebook's own jit).
"""

import json
import sys
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "explore.ipynb"
KERNEL = "jaxhand-test"
OVERRIDES = "N_D, N_T, N_P = 5, 3, 7\nFRAMES = 4\nFRAME = 1\n"
MIN_IMAGES = 10  # figures of steps 2-9 (the notebook draws 11)

pytestmark = [
    pytest.mark.slow,
    # none is raised with the versions installed here; these would come from the Jupyter
    # machinery (its move to platformdirs, its zmq internals), never from the notebook's code,
    # whose warnings reach the kernel's stderr and fail the test below
    pytest.mark.filterwarnings("ignore:Jupyter is migrating its paths:DeprecationWarning"),
    pytest.mark.filterwarnings("ignore::DeprecationWarning:jupyter_client.*"),
    pytest.mark.filterwarnings("ignore::DeprecationWarning:jupyter_core.*"),
    pytest.mark.filterwarnings("ignore::DeprecationWarning:nbclient.*"),
    pytest.mark.filterwarnings("ignore::DeprecationWarning:zmq.*"),
]


def _kernelspec(folder: Path) -> None:
    """Write a kernelspec named ``KERNEL`` that runs this interpreter into ``folder/kernels``."""
    spec = folder / "kernels" / KERNEL
    spec.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    kernel = {"argv": argv, "display_name": "jaxhand test", "language": "python"}
    (spec / "kernel.json").write_text(json.dumps(kernel))


def _parameters_cell(nb) -> int:
    for i, cell in enumerate(nb.cells):
        if "parameters" in cell.metadata.get("tags", []):
            return i
    raise AssertionError("the notebook has no cell tagged 'parameters'")


def test_notebook_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")  # the kernel inherits the environment
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # the notebook's temporary recording
    _kernelspec(tmp_path / "jupyter")
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))  # searched first
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), (
        "commit the notebook with its outputs cleared"
    )
    i = _parameters_cell(nb)
    nb.cells[i].source += "\n# tests/test_notebook.py\n" + OVERRIDES
    client = nbclient.NotebookClient(
        nb,
        kernel_name=KERNEL,
        timeout=300,
        resources={"metadata": {"path": str(NOTEBOOK.parent)}},
    )
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError on the first failing cell
    elapsed = time.perf_counter() - t0

    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= MIN_IMAGES, f"{len(images)} images, expected >= {MIN_IMAGES}"
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "belief = log Φ + messages, up to a constant: True" in text
    assert "mean keypoint error per frame" in text
    # the kernel's stderr: warnings from the notebook's own code would show up here
    stderr = "".join(o.text for o in outputs if o.output_type == "stream" and o.name == "stderr")
    assert "Warning" not in stderr, stderr
    print(f"notebook executed in {elapsed:.1f} s")
