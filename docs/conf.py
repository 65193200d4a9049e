"""Sphinx configuration of the rtcontrol documentation (``pip install -e '.[docs]'``;
``sphinx-build -W -b html docs docs/_build/html``). Builds offline: no
intersphinx fetch, MathJax not needed (no math markup in the pages).

The notebooks (``docs/notebooks`` links to ``notebooks/``) are executed at
build time by myst-nb, on short horizons (``RTCONTROL_FAST=1``, as in the
tests); ``RTCONTROL_FAST=0 sphinx-build ...`` builds them at full length.
Executed notebooks are cached per horizon under ``docs/_build``.
"""

import os
import sys

_JIT = os.environ.get("RTCONTROL_JIT")
os.environ["RTCONTROL_JIT"] = "0"  # document the kernels' Python source
sys.path.insert(0, os.path.abspath(".."))

import rtcontrol  # noqa: E402
from rtcontrol._settings import markdown_table  # noqa: E402
from rtcontrol.loops.registry import LOOPS  # noqa: E402

# the settings tables (settings.md) from the scenarios' declarations, as
# ``rtcontrol settings`` prints them
_GENERATED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "generated")
os.makedirs(_GENERATED, exist_ok=True)
for _name, _kind in LOOPS.items():
    with open(os.path.join(_GENERATED, f"settings-{_name}.inc"), "w") as _f:
        _f.write(markdown_table(_kind.scenario_class))

# the notebooks' kernels inherit this environment: compiled kernels (as a
# user runs them), figures inline, the horizon chosen above
if _JIT is None:
    del os.environ["RTCONTROL_JIT"]
else:
    os.environ["RTCONTROL_JIT"] = _JIT
os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
_FAST = os.environ.setdefault("RTCONTROL_FAST", "1")

project = "rtcontrol"
author = "the rtcontrol developers"
release = version = rtcontrol.__version__
extensions = ["myst_nb", "numpydoc", "sphinx.ext.autodoc", "sphinx.ext.autosummary"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}  # .rst first: autosummary writes it
nb_execution_mode = "cache"
nb_execution_cache_path = os.path.join(os.path.dirname(__file__), "_build",
                                       f".jupyter_cache_{'short' if _FAST != '0' else 'full'}")
nb_execution_timeout = 900  # s per cell (the full-length sweeps of notebook 04)
nb_execution_raise_on_error = True  # a failing cell fails the build
nb_execution_in_temp = True  # files the notebooks write go to a temporary folder
nb_merge_streams = True
root_doc = "index"
exclude_patterns = ["_build"]
html_theme = "pydata_sphinx_theme"
html_theme_options = {"navigation_with_keys": False}
html_static_path = []
default_role = "py:obj"
autosummary_generate = ["api.rst"]
numpydoc_show_class_members = False
numpydoc_validation_checks = set()
myst_heading_anchors = 3
# pages link to files beside the docs (README, benchmarks/): not documents
suppress_warnings = ["myst.xref_missing", "myst.header"]
