"""Sphinx configuration of the rtcontrol documentation (``pip install -e '.[docs]'``;
``sphinx-build -W -b html docs docs/_build/html``). Builds offline: no
intersphinx fetch, MathJax not needed (no math markup in the pages)."""

import os
import sys

os.environ.setdefault("RTCONTROL_JIT", "0")  # document the kernels' Python source
sys.path.insert(0, os.path.abspath(".."))

import rtcontrol  # noqa: E402

project = "rtcontrol"
author = "the rtcontrol developers"
release = version = rtcontrol.__version__
extensions = ["myst_parser", "numpydoc", "sphinx.ext.autodoc", "sphinx.ext.autosummary"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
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
