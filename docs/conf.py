"""Sphinx configuration of the rtcontrol documentation (``pip install -e '.[docs]'``;
``sphinx-build -W -b html docs docs/_build/html``). Builds offline: no
intersphinx fetch, MathJax not needed (no math markup in the pages).

The notebooks (``docs/notebooks`` links to ``notebooks/``) are executed at
build time by myst-nb, on short horizons (``RTCONTROL_FAST=1``, as in the
tests); ``RTCONTROL_FAST=0 sphinx-build ...`` builds them at full length.
Executed notebooks are cached per horizon under ``docs/_build``; on the short
horizon, the executions the tests kept are used where the notebook and the
package have not changed since (``_executed.py``).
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

# the two-mass loop's measured table (two-mass.md) from the CSV its benchmark
# writes (benchmarks/bench_twomass.py)
def _twomass_table(path) -> str:
    import csv
    import math

    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    head = ("| modes | noise | mode | w_f steady | ζ_f steady | settling w_f, ζ_f (ms) | "
            "amplitude / x0 | outside the steps | held | 7 parameters reported |")
    lines = [head, "|" + "---|" * 10]
    groups = {}
    for r in rows:
        groups.setdefault((r["modes"], r["noise"], r["mode"]), []).append(r)

    def span(rs, key, fmt):
        v = [float(r[key]) for r in rs]
        lo, hi = fmt.format(min(v)), fmt.format(max(v))
        return lo if lo == hi else f"{lo}–{hi}"

    for (modes, noise, mode), rs in groups.items():
        seeds = ",".join(r["seed"] for r in rs)
        level = "noise-free" if float(noise) == 0 else (
            f"{-20 * math.log10(float(noise)):.0f} dB, seeds {seeds}")
        amp = f"{span(rs, 'amp_min', '{:.3f}')} … {span(rs, 'amp_max', '{:.3f}')}"
        out = (f"{span(rs, 'amp_min_outside', '{:.3f}')} … "
               f"{span(rs, 'amp_max_outside', '{:.3f}')}")
        lines.append(
            f"| {modes} | {level} | {mode} | {span(rs, 'w_ss', '{:.2g}')} | "
            f"{span(rs, 'zeta_ss', '{:.2g}')} | {span(rs, 'w_settle_ms', '{:.2g}')}, "
            f"{span(rs, 'zeta_settle_ms', '{:.2g}')} | {amp} | {out} | "
            f"{span(rs, 'held', '{:.2f}')} | {span(rs, 'physical_reported', '{:.2f}')} |")
    return "\n".join(lines) + "\n"


with open(os.path.join(_GENERATED, "twomass-table.inc"), "w") as _f:
    _f.write(_twomass_table(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                         "..", "benchmarks", "twomass.csv")))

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
if _FAST != "0":  # the tests' executions on this horizon, where still current
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from pathlib import Path as _Path

    from _executed import reuse as _reuse  # noqa: E402

    _reuse(nb_execution_cache_path, _Path(__file__).resolve().parents[1] / "notebooks")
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
