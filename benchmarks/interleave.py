"""Run a benchmark script beside an older commit, interleaved, and compare.

Timing on these machines moves by 2x between minutes, so a speed figure is
a ratio measured in one run: the script runs alternately on the package of
this tree and on that of `--base` (a git worktree of it on PYTHONPATH), the
same script both times, and every number of every table row it prints is
reduced to its median over the repeats. Usage, from the repository root::

    python benchmarks/interleave.py --base f90ad31 --repeat 5 benchmarks/bench_engines.py

Prints per row label the medians (base, this tree) and their ratio.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import statistics
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
NUMBER = re.compile(r"^-?\d+(\.\d+)?([eE][-+]?\d+)?$")


def rows(text: str) -> dict:
    """Label -> numbers of every line that ends in numbers; the label is the
    line's leading words after the first word of the table's header (the
    last line before it that does not end in a number)."""
    out, table = {}, ""
    for line in text.splitlines():
        words = line.split()
        n = 0
        while n < len(words) and NUMBER.match(words[-1 - n]):
            n += 1
        label = " ".join(words[:len(words) - n])
        if not n:
            table = words[0] if words else ""
        elif label:
            out[f"{table}: {label}"] = [float(v) for v in words[len(words) - n:]]
    return out


def run(script: str, pythonpath: str | None, args) -> dict:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    with tempfile.TemporaryDirectory() as cwd:  # no package from the cwd
        out = subprocess.run([sys.executable, str(ROOT / script), *args], cwd=cwd,
                             env=env, capture_output=True, text=True, check=True)
    return rows(out.stdout)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the older commit")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("script")
    ap.add_argument("args", nargs="*")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tree:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f",
                        tree, a.base], check=True, capture_output=True)
        try:
            runs = {"base": [], "this": []}
            for i in range(a.repeat):
                runs["base"].append(run(a.script, tree, a.args))
                runs["this"].append(run(a.script, str(ROOT), a.args))
                print(f"repeat {i + 1}/{a.repeat} done", file=sys.stderr)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                            tree], capture_output=True)
    print(f"medians over {a.repeat} interleaved runs; base {a.base}")
    for label, first in runs["this"][0].items():
        med = {}
        for side in runs:
            vals = [r[label] for r in runs[side] if label in r and len(r[label]) == len(first)]
            med[side] = [statistics.median(v) for v in zip(*vals)] if vals else None
        if med["base"] is None:
            print(f"{label:40s} (not in base) " + " ".join(f"{v:.3g}" for v in med["this"]))
            continue
        ratios = " ".join(f"{t / b:.2f}" if b else "nan" for b, t in zip(med["base"], med["this"]))
        print(f"{label:40s} base " + " ".join(f"{v:.3g}" for v in med["base"])
              + " | this " + " ".join(f"{v:.3g}" for v in med["this"]) + f" | ratio {ratios}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
