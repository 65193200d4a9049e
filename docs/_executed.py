"""The notebooks executed once, for the tests and the docs.

`tests/test_notebooks.py` executes every notebook on the short horizon (the
docs' horizon, ``RTCONTROL_FAST=1``, figures inline) and keeps the executed
copy in pytest's cache (`keep`); the docs build (`conf.py`) then gives myst-nb
those outputs instead of executing the notebooks again (`reuse`), where the
notebook's code cells and the package's sources are those the copy was
executed with. Anything else is executed by myst-nb as before.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: pytest's cache folder of the executed copies (``config.cache.mkdir``)
FOLDER = ROOT / ".pytest_cache" / "d" / "executed-notebooks"
STAMP = "rtcontrol_sources"


def source_stamp() -> str:
    """A hash of the package's sources (its outputs depend on them)."""
    h = hashlib.sha1()
    for f in sorted((ROOT / "rtcontrol").rglob("*.py")):
        h.update(str(f.relative_to(ROOT)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def keep(executed, path: Path, folder: Path) -> None:
    """Write the executed notebook beside its source stamp."""
    import nbformat

    executed = nbformat.from_dict(json.loads(json.dumps(executed)))
    executed.metadata[STAMP] = source_stamp()
    nbformat.write(executed, folder / Path(path).name)


def reuse(cache_path: str, notebooks: Path, folder: Path = FOLDER) -> list:
    """Put the kept executions that still match into myst-nb's cache.

    Returns the names of the notebooks whose outputs were taken.
    """
    if not folder.is_dir():
        return []
    import nbformat
    from jupyter_cache import get_cache
    from jupyter_cache.base import CacheBundleIn

    stamp, cache, taken = source_stamp(), get_cache(cache_path), []
    for path in sorted(notebooks.glob("*.ipynb")):
        done = folder / path.name
        if not done.exists():
            continue
        executed = nbformat.read(done, as_version=4)
        nb = nbformat.read(path, as_version=4)
        code = [c for c in nb.cells if c.cell_type == "code"]
        ran = [c for c in executed.cells if c.cell_type == "code"]
        if (executed.metadata.get(STAMP) != stamp
                or [c.source for c in code] != [c.source for c in ran]):
            continue  # edited since the tests ran it
        try:
            cache.match_cache_notebook(nb)
            continue  # already in the cache
        except KeyError:
            pass
        for cell, out in zip(code, ran):
            cell.outputs, cell.execution_count = out.outputs, out.execution_count
        cache.cache_notebook_bundle(CacheBundleIn(nb, str(path), data={}),
                                    overwrite=True)
        taken.append(path.name)
    return taken
