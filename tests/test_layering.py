"""Layering of the package: imports go down, never in a circle.

The package is a few packages by role and some modules at the top; each
has a layer, and a module imports only from its own layer or below
(counting the imports inside functions, which are executed just as well,
only later). From the bottom:

0. foundations: ``_jit``, ``_validation``, ``_choices``, ``errors``,
   ``initial`` (the initial states blocks declare), ``reporter`` (stderr lines,
   rate-limited)
1. models and data: ``models``, ``model_parser``, ``io``, ``sampling``,
   ``mimo`` (several degrees of freedom, modal coordinates), ``_modal`` (the
   two-mass model's kernels)
2. ``estimators``: the parameter estimators, each a kernel plus its block
3. ``blocks``: plants, sensor, actuator, gate, observers, controllers,
   safety, the PLL and EKF baselines, the two-mass loop's modal blocks
4. ``design``: observer tuning, Cramér–Rao bounds, identification (no loop
   runs)
5. ``plotting``: figures, on duck-typed results (imports no result module)
6. ``loops``: inside it, from the bottom: the descriptions (``registry``,
   ``scenarios``, ``assembly``), ``results`` (whose ``plot`` imports
   ``plotting``, one layer down), the engines (``python_control``,
   ``compiled``, ``tracker``, ``twomass``, ``twomass_fast``)
7. ``studies``: many runs (metrics, sweeps, comparison, campaign, autotune)
8. entry points: ``cli``, ``__main__``; the catalogue ``rtcontrol`` itself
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
    0: ("_jit", "_validation", "_settings", "_choices", "errors", "initial", "reporter"),
    1: ("models", "model_parser", "io", "sampling", "mimo", "_modal"),
    2: ("estimators",),
    3: ("blocks",),
    4: ("design",),
    5: ("plotting",),
    6: ("loops",),
    7: ("studies",),
    8: ("cli", "__main__", ""),
}

#: Layers inside a package, where its modules depend on each other in order
#: (any other package's modules form one layer)
INNER = {
    "loops": {0: ("", "registry", "scenarios", "assembly"), 1: ("results", "checkpoint"),
              2: ("python_control", "compiled", "tracker", "twomass", "twomass_fast")},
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


def layer_of(module: str) -> tuple:
    """(layer, layer inside its package) of a dotted module name."""
    rel = module.split(".")[1:]
    top = rel[0] if rel else ""
    for layer, names in LAYERS.items():
        if top in names:
            inner = INNER.get(top)
            if inner is None:
                return layer, 0
            sub = rel[1] if len(rel) > 1 else ""
            for k, subs in inner.items():
                if sub in subs:
                    return layer, k
    raise KeyError(module)


def test_cycle_finder_finds_a_cycle_and_no_false_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == []


def test_graph_sees_imports_inside_functions():
    graph = import_graph()
    # results imports plotting only inside TrackingResult.plot
    assert "rtcontrol.plotting" in graph["rtcontrol.loops.results"]
    # a submodule import also runs its package
    assert "rtcontrol.estimators" in graph["rtcontrol.design.identification"]


def test_package_has_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert not cycle, "import cycle: " + " -> ".join(cycle)


def test_every_module_has_a_layer():
    missing = [m for m in import_graph() if not _has_layer(m)]
    assert not missing, f"add these modules to LAYERS or INNER in {__file__}: {missing}"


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


@pytest.mark.parametrize("path", ["rtcontrol.loops.scenarios", "rtcontrol.scenarios"],
                         ids=["path", "earlier-path"])
def test_scenarios_import_without_the_numerical_stack(path):
    # the CLI checks --set values by building the scenario: it must be light
    rc, _, modules = _imported_at_runtime("-c", f"import {path}")
    assert rc == 0 and path in modules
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


@pytest.mark.parametrize("old", sorted(rtcontrol.MOVED))
def test_an_earlier_module_path_is_the_module_at_its_new_path(old):
    import importlib

    new = importlib.import_module(f"rtcontrol.{rtcontrol.MOVED[old]}")
    assert importlib.import_module(f"rtcontrol.{old}") is new
    assert getattr(rtcontrol, old) is new
    assert new.__spec__.name == new.__name__ == f"rtcontrol.{rtcontrol.MOVED[old]}"


def _jit_kernels():
    """(module path, line, name, positional arguments) of every function the
    package compiles (decorated ``jit`` / ``jit_inline``, or passed to them)."""
    out = []
    for path in sorted(ROOT.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        functions = {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        compiled = {n.name for n in functions.values()
                    if any(ast.unparse(d).split("(")[0] in ("jit", "jit_inline")
                           for d in n.decorator_list)}
        for node in ast.walk(tree):  # _se_window = jit(_se_window_loops) ...
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and node.func.id in ("jit", "jit_inline") and node.args
                    and isinstance(node.args[0], ast.Name)):
                compiled.add(node.args[0].id)
        for name in compiled & set(functions):
            fn = functions[name]
            n = len(fn.args.posonlyargs) + len(fn.args.args)
            out.append((path.relative_to(ROOT.parent), fn.lineno, name, n))
    return out


def test_no_compiled_kernel_takes_more_than_12_positional_arguments():
    kernels = _jit_kernels()
    assert len(kernels) > 100  # the scan sees them at all
    wide = sorted(f"{p}:{line} {name} ({n})" for p, line, name, n in kernels if n > 12)
    assert not wide, ("kernels with more than 12 positional arguments (pass a "
                      "plan, a NamedTuple of their settings):\n" + "\n".join(wide))
