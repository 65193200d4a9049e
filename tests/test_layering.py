"""Layering of the package: imports go down, never in a circle.

Every module of `rtcontrol` has a layer; a module imports only modules of
its own layer or below (counting the imports inside functions, which are
executed just as well, only later). From the bottom:

0. foundations: ``_jit``, ``_validation``, ``_choices``, ``errors``,
   ``initial`` (the initial states blocks declare)
1. models and data: ``models``, ``model_parser``, ``io``
2. blocks, each a kernel plus its python-control factory: ``sampling``,
   ``plants``, ``observers``, ``controllers``, ``safety``, ``estimators``
   (and its modules), ``baselines``, ``sensor``, ``actuator``, ``gate``,
   ``pll`` (the PLL baseline's kernels), ``mimo`` (several degrees of freedom),
   ``mimo_blocks`` (the two-mass loop's hold, observer, controller)
3. settings, the loop descriptions and offline paths: ``scenarios``,
   ``registry`` (the loop kinds), ``assembly`` (a loop's block settings),
   ``identification``, ``bounds`` (Cramér–Rao bounds)
4. observer design on the blocks (systems, no loop runs): ``tuning``
5. figures, on duck-typed results (imports no result module): ``plotting``
6. results and metrics: ``analysis`` (``TrackingResult.plot`` imports
   ``plotting``, one layer down)
7. loop drivers: ``loops``, ``fast``, ``tracker`` (the loop without its
   plant, sample by sample), ``twomass`` (the two-mass loop)
8. studies over many runs: ``metrics`` (one run's figures), ``sweeps``
   (``sweep`` on an executor), ``comparison`` (``compare``,
   ``delta_obs_study``), ``campaign`` (the fault campaign), ``autotuning``
9. entry points: ``cli``, ``__main__``; the catalogue ``rtcontrol`` itself
   imports its names lazily, by string.

Importing ``a.b.c`` also runs the package ``a.b`` first, so that package is an
import too (except for a module inside it). The catalogue and the command
line must stay light: ``import rtcontrol`` loads neither python-control nor
matplotlib, ``rtcontrol --help`` and argument errors answer without them. The
time ``rtcontrol --help`` takes is measured in benchmarks/README.md, not here
(no timing in unit tests); the bound below only catches a hang.
"""

import ast
import os
import pathlib
import shutil
import subprocess
import sys
import time

import pytest

import rtcontrol

ROOT = pathlib.Path(rtcontrol.__file__).parent

LAYERS = {
    0: ("_jit", "_validation", "_choices", "errors", "initial"),
    1: ("models", "model_parser", "io"),
    2: ("sampling", "plants", "observers", "controllers", "safety", "estimators",
        "sensor", "actuator", "gate",
        "baselines", "pll", "mimo", "mimo_blocks"),
    3: ("scenarios", "registry", "assembly", "identification", "bounds"),
    4: ("tuning",),
    5: ("plotting",),
    6: ("analysis",),
    7: ("loops", "fast", "tracker", "twomass"),
    8: ("metrics", "sweeps", "comparison", "campaign", "autotuning"),
    9: ("cli", "__main__", ""),
}


def _modules() -> dict:
    """Dotted name -> (path, is_package) of every module of the package."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if package else parts)] = (path, package)
    return out


def _imported(node, name: str, package: bool) -> list:
    """Dotted names an import statement of module `name` may load."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level:  # relative: from the module's package, up level - 1
        base = (name if package else name.rpartition(".")[0]).split(".")
        base = ".".join(base[:len(base) - node.level + 1])
        source = f"{base}.{node.module}" if node.module else base
    else:
        source = node.module
    # ``from pkg import sub`` loads pkg and, if it is a module, pkg.sub
    return [source] + [f"{source}.{a.name}" for a in node.names]


def import_graph() -> dict:
    """Module -> set of package modules it imports, anywhere in its code."""
    modules = _modules()
    graph = {}
    for name, (path, package) in modules.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for target in _imported(node, name, package):
                parts = target.split(".")
                # the target and every package above it run on import,
                # except the packages that contain the importing module
                for i in range(1, len(parts) + 1):
                    dep = ".".join(parts[:i])
                    inside = name == dep or name.startswith(dep + ".")
                    if dep in modules and not inside:
                        edges.add(dep)
        graph[name] = edges
    return graph


def find_cycle(graph: dict) -> list:
    """One cycle of `graph` as [a, b, ..., a], or [] if there is none."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = "done"
        return []

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return []


def layer_of(module: str) -> int:
    """Layer of a dotted module name (a subpackage's modules share its layer)."""
    rel = module.split(".")[1:]
    top = rel[0] if rel else ""
    for layer, names in LAYERS.items():
        if top in names:
            return layer
    raise KeyError(module)


def test_cycle_finder_finds_a_cycle_and_no_false_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == []


def test_graph_sees_imports_inside_functions():
    graph = import_graph()
    # analysis imports plotting only inside TrackingResult.plot
    assert "rtcontrol.plotting" in graph["rtcontrol.analysis"]
    # an absolute submodule import also runs its package
    assert "rtcontrol.estimators" in graph["rtcontrol.identification"]


def test_package_has_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert not cycle, "import cycle: " + " -> ".join(cycle)


def test_every_module_has_a_layer():
    missing = [m for m in import_graph() if not _has_layer(m)]
    assert not missing, f"add these modules to LAYERS in {__file__}: {missing}"


def _has_layer(module: str) -> bool:
    try:
        layer_of(module)
    except KeyError:
        return False
    return True


def test_imports_go_down_the_layers():
    graph = import_graph()
    up = sorted(f"{a} (layer {layer_of(a)}) imports {b} (layer {layer_of(b)})"
                for a, deps in graph.items() if _has_layer(a)
                for b in deps if _has_layer(b) and layer_of(b) > layer_of(a))
    assert not up, "upward imports:\n" + "\n".join(up)


def _imported_at_runtime(*args: str) -> tuple:
    """Run ``python -X importtime *args``; (returncode, stderr lines, modules)."""
    env = dict(os.environ, MPLBACKEND="Agg")
    run = subprocess.run([sys.executable, "-X", "importtime", *args],
                         capture_output=True, text=True, env=env)
    lines, modules = [], set()
    for line in run.stderr.splitlines():
        if line.startswith("import time:"):
            name = line.rpartition("|")[2].strip()
            if name != "imported package":  # the header line
                modules.add(name)
        else:
            lines.append(line)
    return run.returncode, lines, modules


def test_import_rtcontrol_imports_neither_pyplot_nor_control():
    rc, _, modules = _imported_at_runtime("-c", "import rtcontrol")
    assert rc == 0
    assert "rtcontrol" in modules  # the parse sees the imports at all
    assert "matplotlib.pyplot" not in modules
    assert "control" not in modules


def test_scenarios_import_without_the_numerical_stack():
    # the CLI checks --set values by building the scenario: it must be light
    rc, _, modules = _imported_at_runtime("-c", "import rtcontrol.scenarios")
    assert rc == 0 and "rtcontrol.scenarios" in modules
    heavy = sorted(m for m in modules if m.split(".")[0] in ("control", "scipy",
                                                             "matplotlib"))
    assert not heavy, f"import rtcontrol.scenarios loads {heavy[:5]}"


@pytest.mark.parametrize("value, message", [
    ("abc", r"error: --set L must be an integer; got L='abc'"),
    ("5",   r"error: L must be an integer >= 10; got L=5"),
], ids=["not-a-number", "out-of-range"])
def test_argument_errors_answer_before_the_numerical_stack(value, message):
    rc, lines, modules = _imported_at_runtime("-m", "rtcontrol", "run", "linear",
                                              "--set", f"L={value}")
    assert rc == 2
    assert lines == [message]
    assert "control" not in modules and "scipy" not in modules


def test_help_exits_0():
    exe = shutil.which("rtcontrol")
    cmd = [exe] if exe else [sys.executable, "-m", "rtcontrol"]
    t0 = time.perf_counter()
    run = subprocess.run(cmd + ["--help"], capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    assert run.returncode == 0
    assert "usage: rtcontrol" in run.stdout
    # loose: catches an import of the numerical stack on a loaded machine only
    # roughly; the 0.5 s goal is measured in benchmarks/README.md
    assert elapsed < 5.0
