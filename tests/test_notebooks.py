"""Execute every notebook under notebooks/ top to bottom (STYLE.md, section 8).

Each notebook runs in a fresh kernel with ``RTCONTROL_FAST=1`` (its first
cell shortens ``t_sim``) and figures inline, as the docs build runs it, in a
temporary working directory; a cell that raises fails the test with the
cell's traceback. The executed copy is kept in pytest's cache, where the docs
build takes its outputs instead of executing the notebook again
(``docs/_executed.py``).

The kernel is the ``python3`` kernel of *this* interpreter: ipykernel's
built-in kernelspec (``ipykernel.kernelspec.RESOURCES``, argv from
``sys.executable``), whatever kernelspecs are registered in
``~/.local/share/jupyter``, the environment or the system. The test needs no
``python -m ipykernel install`` and runs the notebooks against the package
installed where pytest runs. nbformat, nbclient and ipykernel come with the
test extra (``pip install -e .[test]``).
"""

import re
import sys
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import AsyncKernelManager
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError
from traitlets import default

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
CELL_TIMEOUT = 600  # s per cell; the FAST runs take seconds
ANSI = re.compile(r"\x1b\[[0-9;]*m")


class ThisInterpreterKernelManager(AsyncKernelManager):
    """Kernel manager that only knows ipykernel's built-in python3 spec."""

    @default("kernel_spec_manager")
    def _kernel_spec_manager_default(self):
        # no kernel directories: 'python3' resolves to ipykernel's own spec,
        # whose argv starts with sys.executable
        return KernelSpecManager(kernel_dirs=[], ensure_native_kernel=True)


def test_notebooks_are_found():
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOK_DIR}"


def test_kernel_is_this_interpreter():
    spec = ThisInterpreterKernelManager(kernel_name="python3").kernel_spec
    assert spec.argv[0] == sys.executable


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch, request):
    # the kernel inherits the environment of this process (the docs build's)
    monkeypatch.setenv("RTCONTROL_FAST", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        kernel_manager_class=ThisInterpreterKernelManager,
        resources={"metadata": {"path": str(tmp_path)}},  # the kernel's cwd
    )
    try:
        client.execute()
    except CellExecutionError as err:
        failure = ANSI.sub("", str(err))  # the cell's traceback, uncoloured
    else:
        failure = None
    if failure is not None:  # outside the except: no chained traceback
        pytest.fail(f"{path.name} failed:\n{failure}", pytrace=False)
    if request.config.cache is not None:
        sys.path.insert(0, str(NOTEBOOK_DIR.parent / "docs"))
        from _executed import keep

        keep(nb, path, request.config.cache.mkdir("executed-notebooks"))


def test_every_notebook_cell_has_an_id():
    import json
    import pathlib

    for path in sorted((pathlib.Path(__file__).parents[1] / "notebooks").glob("*.ipynb")):
        cells = json.loads(path.read_text())["cells"]
        assert all("id" in c for c in cells), path.name


def test_no_notebook_names_an_internal_issue():
    import pathlib
    import re

    for path in sorted((pathlib.Path(__file__).parents[1] / "notebooks").glob("*.ipynb")):
        assert not re.search(r"(?i)issue \d", path.read_text()), path.name
