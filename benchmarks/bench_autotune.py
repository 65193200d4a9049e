"""Which optimiser for `rtcontrol.autotune`: measured at the same budget.

Run from the repository root::

    python benchmarks/bench_autotune.py                  # ~25 min on 2 cores
    python benchmarks/bench_autotune.py --budget 40 --repeats 1
    python benchmarks/bench_autotune.py --out benchmarks/autotune_optimisers.csv

What it measures (issue 16, item 3: "choose by measurement and say why").
The problem is the one ``rtcontrol tune linear --set t_sim=0.036 --noise
2e-5`` solves (`rtcontrol.autotuning.TuneProblem`: the linear loop at 60 dB,
the default knobs `DEFAULT_KNOBS`, seeds 1-5, cost = settle / cap + 10 x the
constraint violation). Each optimiser gets the same number of candidates
(--budget, default 100; the default settings are the first candidate of
every method) and is repeated with --repeats optimiser seeds (default 2):

- ``de``: scipy's `differential_evolution` as `autotune` runs it
  (integrality, deferred updating, the population as one batch);
- ``random``: Latin-hypercube random search (`autotune(method='random')`);
- ``cma``: CMA-ES (the ``cma`` package, if installed) on the unit box,
  integer knobs rounded, population = `autotune`'s DE population;
- ``tpe``: optuna's TPE sampler as `autotune` runs it (the default; asked
  in batches of the DE population's size, so that the executor is used
  alike).

Reported per (method, repeat): the best feasible cost and settling time on
the tuning seeds, and that candidate's settling and error ratio re-run on
seeds 6-10. Candidates run on one process pool of 2 workers.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time

import numpy as np

import rtcontrol
from rtcontrol.autotuning import DEFAULT_KNOBS, TuneProblem, _batch_size, autotune
from rtcontrol.sweeps import local_pool

REPORT = (6, 7, 8, 9, 10)


def _problem(pool, seeds=(1, 2, 3, 4, 5)):
    sc = rtcontrol.LinearScenario(t_sim=0.036)
    return TuneProblem(sc, DEFAULT_KNOBS["linear"], noise=2e-5, seeds=seeds,
                       executor=pool)


def run_cma(problem, budget: int, seed: int):
    import cma
    lo, hi = np.array(problem.bounds).T
    unit0 = (problem.default_x() - lo) / (hi - lo)
    problem.evaluate([problem.default_x()])
    es = cma.CMAEvolutionStrategy(unit0, 0.3, {"bounds": [0, 1], "seed": seed + 1,
                                               "popsize": _batch_size(budget, len(lo)),
                                               "verbose": -9})
    while len(problem.history) < budget:
        xs = es.ask()
        figs = problem.evaluate([lo + np.clip(x, 0, 1) * (hi - lo) for x in xs])
        es.tell(xs, [f["cost"] for f in figs])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--first", type=int, default=0, help="first optimiser seed")
    ap.add_argument("--methods", default="de,random,cma,tpe")
    ap.add_argument("--out", metavar="FILE.csv")
    args = ap.parse_args(argv)
    rows = []
    sc = rtcontrol.LinearScenario(t_sim=0.036)
    with local_pool(2) as pool:
        for method in args.methods.split(","):
            for rep in range(args.first, args.first + args.repeats):
                t0 = time.perf_counter()
                if method in ("de", "tpe", "random"):
                    res = autotune(sc, noise=2e-5, budget=args.budget, method=method,
                                   executor=pool, seed=rep, report_seeds=REPORT,
                                   progress=False)
                    history = res.history
                else:
                    try:
                        problem = _problem(pool)
                        run_cma(problem, args.budget, rep)
                    except ImportError as exc:
                        print(f"{method}: skipped ({exc})", file=sys.stderr)
                        break
                    history = problem.history
                wall = time.perf_counter() - t0
                feas = [p for p in history if p["feasible"]]
                best = min(feas or history, key=lambda p: p["cost"])
                report = _problem(pool, REPORT)
                rep_fig = report.evaluate([np.array([best[k] for k in report.names],
                                                    float)])[0]
                row = {"method": method, "repeat": rep, "candidates": len(history),
                       "wall_s": wall, "best_cost": best["cost"],
                       "best_settle": best["settle"], "best_error": best["error"],
                       "report_settle": rep_fig["settle"],
                       "report_error": rep_fig["error"],
                       "report_default_settle": report.reference["settle"],
                       **{k: best[k] for k in report.names}}
                rows.append(row)
                print(", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                for k, v in row.items()), flush=True)
    if args.out and rows:
        with open(args.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
