"""The loops: their descriptions and the engines that run them.

- `registry`: the loop kinds (which blocks, kernels, signals each loop has)
- `scenarios`: the settings of a run (Table 1, Table 2, the two-mass loop)
- `assembly`: a scenario's loop description (`loop_parts`): every block's
  settings, its ports and the wiring derived from them
- `python_control`: the loop as a `control.interconnect`, `simulate`
- `compiled`: the same kernels in one compiled loop (`simulate_batch`)
- `tracker`: the loop without its plant, one sample at a time
- `results`: `TrackingResult` and its figures of merit
- `twomass`: the two-mass (MIMO) loop

The names of `python_control` are also names of this package
(``from rtcontrol.loops.python_control import linear_loop``); they are imported on first
use, so that importing the registry stays light.
"""

import importlib as _importlib
import importlib.util as _util


def __getattr__(name: str):
    if name.startswith("__"):
        raise AttributeError(name)
    if _util.find_spec(f"{__name__}.{name}") is not None:  # a submodule
        return _importlib.import_module(f".{name}", __name__)
    module = _importlib.import_module(".python_control", __name__)
    try:
        return getattr(module, name)
    except AttributeError:
        raise AttributeError(f"module 'rtcontrol.loops.python_control' has no attribute {name!r}") from None
