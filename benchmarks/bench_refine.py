"""The grey-box refinement against the modulating-function fit it starts from.

    python benchmarks/bench_refine.py            # both tables (~3 min)
    python benchmarks/bench_refine.py --quick    # the accuracy table only

Writes ``benchmarks/refine.csv`` (accuracy) and ``benchmarks/refine_speed.csv``
(cost), which docs/refine.md includes. The recordings are
tests/test_identification.py's: solve_ivp (DOP853, rtol 1e-11) of
m x'' + d x' + k1 x + k3 x^3 + p0 = u (m 1, d 0.05, k1 1, k3 0.5, p0 0.1),
a smooth multisine around the resonance, 10 samples per period, 60 periods;
the validation recording another multisine. Noise: sigma = 10 % of RMS(x)
(20 dB), white or through a 2nd-order Butterworth low-pass cut off at the
resonance; seeds 1-20.

Accuracy rows: coverage (share of seeds x unknowns with the truth within 2
reported standard errors), the worst validation RMS over the seeds relative
to the noise, the noise-free relative error, the standard errors of two
recordings of the same input fitted together relative to one's (mean over
5 seeds; 1/sqrt(2) = 0.707 is the information limit) and the input gain's
coverage at 40 dB (``2e-3*ddx + ... = b*u``, seeds 1-10).

Speed rows: the command line ``estimate --model ... --refine`` on a
65 000-sample recording (6500 periods, 5 unknowns) end to end, the
refinement alone, and one simulation of the model over the recording
(`simulate_model`, what ``--validate`` runs).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.signal

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import rtcontrol as rt  # noqa: E402
from rtcontrol.identification import simulate_model, validate  # noqa: E402
from rtcontrol.model_parser import parse_model  # noqa: E402
from test_identification import MODEL, OTHER, TRUTH, recording  # noqa: E402

NAMES = MODEL.unknowns
TEXT = "m*ddx + d*dx + k1*x + k3*x^3 + p0 = u"


def _white(seed, n):
    return np.random.default_rng(seed).standard_normal(n)


def _lowpass(seed, n):
    b, a = scipy.signal.butter(2, 0.2)
    w = scipy.signal.lfilter(b, a, _white(seed, n + 200))[200:]
    return w / w.std()


def _covered(est, truth) -> int:
    return sum(abs(est.params_[n] - truth[n]) <= 2 * est.stderr_[n] for n in truth)


def accuracy() -> list:
    t, u, x, _ = recording(10)
    t2, u2, x2, _ = recording(10, OTHER)
    sigma = 0.1 * math.sqrt(np.mean(x**2))
    rows = []
    for label, noise in (("white", _white), ("low-pass", _lowpass)):
        hits, worst = [0, 0], [0.0, 0.0]
        for seed in range(1, 21):
            y = x + sigma * noise(seed, x.size)
            y2 = x2 + sigma * noise(1000 + seed, x2.size)
            fits = [rt.batch_estimate(MODEL, t, u, y)]
            fits.append(rt.refine(MODEL, t, u, y, start=fits[0]))
            for i, e in enumerate(fits):
                hits[i] += _covered(e, TRUTH)
                val = validate(MODEL, [e.params_[n] for n in NAMES], t2, u2, y2)
                worst[i] = max(worst[i], val["rms"] / sigma)
        rows.append((f"20 dB {label}: coverage within 2 SE", *(f"{h} %" for h in hits),
                     ">= 85 %" if label == "white" else ">= 80 %"))
        rows.append((f"20 dB {label}: worst validation RMS / noise",
                     *(f"{w:.3f}" for w in worst), "<= 1.1" if label == "white" else ""))
    fits = [rt.batch_estimate(MODEL, t, u, x)]
    fits.append(rt.refine(MODEL, t, u, x, start=fits[0]))
    errs = [max(abs(e.params_[n] / TRUTH[n] - 1) for n in NAMES) for e in fits]
    rows.append(("noise-free: largest relative error", *(f"{e:.1e}" for e in errs),
                 "<= 1e-4"))
    ratios = [[], []]
    for seed in range(1, 6):
        ya, yb = x + sigma * _white(seed, x.size), x + sigma * _white(100 + seed, x.size)
        for i, f in enumerate((rt.batch_estimate, rt.refine)):
            one = np.array([f(MODEL, t, u, ya).stderr_[n] for n in NAMES])
            two = np.array([f(MODEL, [t, t], [u, u], [ya, yb]).stderr_[n] for n in NAMES])
            ratios[i].append(two / one)
    worst_ratio = [float(np.max(np.mean(r, axis=0))) for r in ratios]
    rows.append(("two recordings: SE / one recording's (worst unknown)",
                 *(f"{r:.3f}" for r in worst_ratio), f"<= {1.1 / math.sqrt(2):.3f}"))
    gained = parse_model("2e-3*ddx + d*dx + k1*x + k3*x^3 + p0 = b*u")
    b_hits = [0, 0]
    for seed in range(1, 11):
        y = x + 0.01 * math.sqrt(np.mean(x**2)) * _white(seed, x.size)
        fits = [rt.batch_estimate(gained, t, u / 2, y)]
        fits.append(rt.refine(gained, t, u / 2, y, start=fits[0]))
        for i, e in enumerate(fits):
            b_hits[i] += abs(e.params_["b"] - 4e-3) <= 2 * e.stderr_["b"]
    rows.append(("40 dB input gain b: within 2 SE (10 seeds)", *map(str, b_hits),
                 "within 2 SE"))
    return rows


def speed() -> list:
    t, u, x, _ = recording(10, periods=6500)
    y = x + 0.1 * math.sqrt(np.mean(x**2)) * _white(1, x.size)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "long.csv")
        np.savetxt(path, np.c_[t, u, y], delimiter=",", header="t,u,y", comments="")
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "rtcontrol", "estimate", "--model",
                               TEXT, "--data", path, "--refine"], capture_output=True,
                              text=True, cwd=ROOT)
        cli = time.perf_counter() - t0
        if done.returncode:
            raise SystemExit(done.stderr)
    start = rt.batch_estimate(MODEL, t, u, y)
    t0 = time.perf_counter()
    est = rt.refine(MODEL, t, u, y, start=start, progress=False)
    alone = time.perf_counter() - t0
    theta = [est.params_[n] for n in NAMES]
    t0 = time.perf_counter()
    simulate_model(MODEL, theta, t, u, 0.5, 0.0)
    sim = time.perf_counter() - t0
    rows.append((f"estimate --refine, {t.size} samples, 5 unknowns (CLI, end to end)",
                 f"{cli:.1f} s", "<= 120 s"))
    rows.append((f"refine alone ({est.n_windows_} segments of {est.M_} samples, "
                 f"{est.n_iter_} iterations)", f"{alone:.1f} s", ""))
    rows.append((f"one simulation of {t.size} samples (simulate_model)", f"{sim:.2f} s",
                 ""))
    return rows


def _write(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    for row in [header, *rows]:
        print(" | ".join(row))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the accuracy table only")
    args = ap.parse_args()
    here = Path(__file__).resolve().parent
    _write(here / "refine.csv", ("quantity", "modulating fit", "refined", "criterion"),
           accuracy())
    if not args.quick:
        _write(here / "refine_speed.csv", ("run", "time", "criterion"), speed())


if __name__ == "__main__":
    main()
