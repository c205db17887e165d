"""``docs/tutorial.ipynb`` runs top to bottom on this project's Python (nbclient, an ipykernel of this very
interpreter), and is kept in git without outputs."""

import json
import sys
import time
from pathlib import Path

import nbformat
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "tutorial.ipynb"
CELL_TIMEOUT_S = 300


def test_the_notebook_is_stored_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)


def test_the_notebook_runs_on_this_projects_python(tmp_path):
    # A kernel spec of our own, so that no kernel installed elsewhere on the machine answers to the name.
    spec = tmp_path / "kernels" / "neuroflyer"
    spec.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    (spec / "kernel.json").write_text(json.dumps({"argv": argv, "language": "python", "display_name": "nf"}))
    specs = KernelSpecManager(kernel_dirs=[str(spec.parent)], ensure_native_kernel=False)
    kernel = KernelManager(kernel_name="neuroflyer", kernel_spec_manager=specs)

    nb = nbformat.read(NOTEBOOK, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell("import sys; print(sys.executable)"))
    client = NotebookClient(
        nb, km=kernel, timeout=CELL_TIMEOUT_S, resources={"metadata": {"path": str(tmp_path)}}
    )
    t0 = time.perf_counter()
    try:
        client.execute()  # raises CellExecutionError, with the cell and its traceback, where a cell fails
    finally:
        if kernel.has_kernel:  # nbclient leaves a kernel it was handed running; later tests count children
            kernel.shutdown_kernel(now=True)
    wall = time.perf_counter() - t0

    def text(cell) -> str:
        return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")

    assert text(nb.cells[-1]).strip() == sys.executable
    out = "\n".join(text(c) for c in nb.cells if c.cell_type == "code")
    assert "'SdnnPolicy'" in out and "agree bit for bit" in out and "threshold 0.4:" in out
    figures = [
        o for c in nb.cells if c.cell_type == "code" for o in c.outputs if "image/png" in o.get("data", {})
    ]
    assert len(figures) == 3, "the flight, the activity and the frontier"
    print(f"the notebook ran in {wall:.1f} s")
