"""Sweep speed-up: 1 worker against 2 local workers (and a Dask LocalCluster).

Run from the repository root::

    python benchmarks/bench_sweep.py            # ~3 min on 2 cores
    python benchmarks/bench_sweep.py --dask     # also a Dask LocalCluster
    python benchmarks/bench_sweep.py --json sweep.json

What it measures (issue 16). One sweep of the linear loop at 60 dB (noise
2e-5), default estimator (oe), ``t_sim`` = 0.12 s (33 000 samples, 1.1-2.5
s a run on the compiled engine, depending on N_exc): ``N_exc`` in 8 values x seeds 1-5 = 40
points. Each configuration runs in a fresh Python process and is timed from
the process start to its exit, so start-up (imports, the pool, numba's
cache) is included: 1 worker (in-process), 2 local workers (a process
pool), and with ``--dask`` a 2-process `LocalCluster` (its start included).
The tables (rows sorted, timing columns dropped) must be identical.
Goal: 1 worker / 2 workers >= 1.7.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

GRID = "N_exc=20;30;40;50;60;70;80;90"
T_SIM = 0.12
NOISE = 2e-5
SEEDS = 5

_CHILD = r"""
import sys, json, time
import rtcontrol
from rtcontrol.sweeps import sweep
how, path = sys.argv[1], sys.argv[2]
sc = rtcontrol.LinearScenario(t_sim=float(sys.argv[3]))
grid = {"N_exc": [int(v) for v in sys.argv[4].split(";")]}
kw = dict(noises=(float(sys.argv[5]),), seeds=int(sys.argv[6]), scenario=sc,
          progress=False)
if how == "dask":
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cl, Client(cl) as client:
        t = sweep("linear", grid, executor=client.get_executor(), **kw)
else:
    t = sweep("linear", grid, workers=int(how), **kw)
with open(path, "w") as f:
    json.dump({"rows": t.without_timing(),
               "run_s": [r["wall_s"] for r in t.rows]}, f)
"""


def run(how: str, folder: str) -> dict:
    path = os.path.join(folder, f"{how}.json")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", _CHILD, how, path, str(T_SIM),
                    GRID.split("=", 1)[1], str(NOISE), str(SEEDS)], check=True)
    wall = time.perf_counter() - t0
    with open(path) as f:
        out = json.load(f)
    out["wall_s"] = wall
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dask", action="store_true", help="also a Dask LocalCluster")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    # warm numba's cache once, so that neither timed configuration compiles
    subprocess.run([sys.executable, "-c", "import rtcontrol; from rtcontrol.fast "
                    "import simulate_run; simulate_run(rtcontrol.LinearScenario(), "
                    "noise=1e-5, seed=1, progress=False)"], check=True)
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        for how in ("1", "2", *(("dask",) if args.dask else ())):
            results[how] = run(how, folder)
            r = results[how]
            print(f"{how:>5} worker(s): {len(r['rows'])} points in {r['wall_s']:.1f} s "
                  f"(runs {min(r['run_s']):.2f}-{max(r['run_s']):.2f} s each)",
                  flush=True)
    same = all(r["rows"] == results["1"]["rows"] for r in results.values())
    speedup = results["1"]["wall_s"] / results["2"]["wall_s"]
    print(f"speed-up 1 -> 2 workers, start-up included: {speedup:.2f} (goal >= 1.7)")
    if args.dask:
        print(f"speed-up 1 -> Dask LocalCluster(2): "
              f"{results['1']['wall_s'] / results['dask']['wall_s']:.2f}")
    print(f"tables identical (rows sorted, timing dropped): {same}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({k: {"wall_s": v["wall_s"], "points": len(v["rows"])}
                       for k, v in results.items()} | {"speedup": speedup,
                                                        "identical": same}, f)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
