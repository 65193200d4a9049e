"""The package catalogue: lazy, complete, and light to import.

`import rtcontrol` and the command line's argument parsing load neither
python-control nor scipy nor matplotlib (python-control alone imports
matplotlib.pyplot and takes seconds); the public names load their module on
first use.
"""

import subprocess
import sys

import rtcontrol

HEAVY = ("control", "scipy", "matplotlib", "filterpy", "numba")


def _loaded_after(code: str) -> list:
    out = subprocess.run(
        [sys.executable, "-c", code + "\nimport sys\nprint(sorted({m.split('.')[0] "
         "for m in sys.modules} & set(" + repr(HEAVY) + ")))"],
        capture_output=True, text=True, check=True)
    return eval(out.stdout.strip().splitlines()[-1])


def test_import_rtcontrol_loads_no_numerical_stack():
    assert _loaded_after("import rtcontrol") == []


def test_cli_parses_arguments_without_the_numerical_stack():
    code = ("from rtcontrol.cli import _build_parser\n"
            "_build_parser().parse_args(['run', 'linear', '--noise', '1e-5'])")
    assert _loaded_after(code) == []


def test_every_public_name_resolves_and_is_listed():
    for name in rtcontrol.__all__:
        assert getattr(rtcontrol, name) is not None, name
    assert set(rtcontrol.__all__) <= set(dir(rtcontrol))
    assert rtcontrol.LinearScenario().L == 150


def test_submodules_resolve_as_attributes():
    # notebooks use rtcontrol.plotting.*, rtcontrol.analysis.* without importing
    code = "import rtcontrol\nprint(rtcontrol.analysis.peak_ratio.__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == "peak_ratio"


def test_unknown_name_is_an_attribute_error():
    try:
        rtcontrol.no_such_name  # noqa: B018
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:
        raise AssertionError("no AttributeError")


def test_every_name_the_readme_cites_is_where_it_says():
    """``rt.<name>`` and ``rtcontrol.<module>[.<name>]`` in the README and the
    docs pages resolve."""
    import importlib
    import pathlib
    import re

    root = pathlib.Path(__file__).parents[1]
    text = "\n".join(p.read_text() for p in [root / "README.md",
                                              *sorted((root / "docs").glob("*.md"))])
    refs = set(re.findall(r"\b(rt|rtcontrol)\.([A-Za-z_][A-Za-z0-9_.]*[A-Za-z0-9_])", text))
    assert len(refs) > 20
    missing = []
    for root, path in sorted(refs):
        parts = path.split(".")
        obj = importlib.import_module("rtcontrol")
        for i, part in enumerate(parts):
            try:
                obj = getattr(obj, part)
            except AttributeError:
                try:
                    obj = importlib.import_module("rtcontrol." + ".".join(parts[:i + 1]))
                except ImportError:
                    missing.append(f"{root}.{path}")
                    break
    assert not missing, f"the README cites names that do not exist: {missing}"


def test_the_readme_is_a_five_minute_page_whose_links_exist():
    import pathlib
    import re

    root = pathlib.Path(__file__).parents[1]
    readme = (root / "README.md").read_text()
    assert len(readme.split()) <= 1500  # wc -w, code blocks included
    for page in [root / "README.md", *sorted((root / "docs").glob("*.md"))]:
        text = page.read_text()
        for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text) + re.findall(
                r"^:file: (\S+)", text, re.M):
            if "://" not in target:
                assert (page.parent / target).exists(), f"{page.name} links {target}"
