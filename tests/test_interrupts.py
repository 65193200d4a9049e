"""Interrupted and abandoned runs: Ctrl-C and SIGTERM to `rtcontrol track`,
a client that never reads stderr, outputs that appear whole or not at all,
pool workers that end with their parent."""

import math
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from rtcontrol.io import atomic_write
from rtcontrol.reporter import Reporter


def _track(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "rtcontrol", "track", *args],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, bufsize=1, **kw)


YS = [f"{0.02 * math.cos(0.063 * k)!r}" for k in range(120)]


@pytest.fixture(scope="module")
def whole():
    run = subprocess.run([sys.executable, "-m", "rtcontrol", "track", "linear"],
                         input="\n".join(YS) + "\n", text=True, capture_output=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    return run.stdout.splitlines()


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["SIGINT", "SIGTERM"])
def test_a_signal_ends_track_with_its_log_and_checkpoint(tmp_path, whole, sig, code):
    log, ck = tmp_path / "log.csv", tmp_path / "ck.json"
    p = _track("linear", "--log", str(log), "--checkpoint", str(ck))
    answers = []
    for y in YS[:70]:
        p.stdin.write(y + "\n")
        p.stdin.flush()
        answers.append(p.stdout.readline().strip())  # answered: it waits again
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert err.splitlines() == [f"rtcontrol track: stopped by {sig.name} after 70 "
                                f"samples; wrote {log}, {ck}"]
    assert answers == whole[:70]
    assert len(log.read_text().splitlines()) == 71  # header and 70 rows
    rest = subprocess.run([sys.executable, "-m", "rtcontrol", "track", "linear",
                           "--resume", str(ck)], input="\n".join(YS[70:]) + "\n",
                          text=True, capture_output=True, timeout=300)
    assert rest.returncode == 0, rest.stderr
    assert rest.stdout.splitlines() == whole[70:]  # bit-identical continuation


def test_track_answers_5000_lost_samples_with_stderr_unread():
    p = _track("linear")  # stderr is a pipe this test never reads
    n = 5000

    def feed():
        for _ in range(n):
            p.stdin.write("nan\n")
        p.stdin.close()

    threading.Thread(target=feed, daemon=True).start()
    got = 0
    deadline = time.monotonic() + 240
    while got < n and time.monotonic() < deadline:
        line = p.stdout.readline()
        if not line:
            break
        assert math.isfinite(float(line))
        got += 1
    assert got == n
    assert p.wait(timeout=60) == 0
    err = p.stderr.read().splitlines()
    assert len(err) <= 10 and err[-1] == f"{n} lost-sample events in all", err


def test_the_reporter_counts_after_the_first_events():
    lines, now = [], [0.0]

    class Stream:
        def write(self, text):
            lines.append(text.rstrip("\n"))

        def flush(self):
            pass

    r = Reporter(Stream(), first=2, interval=1.0, longest=4.0, clock=lambda: now[0])
    for k in range(100):
        now[0] = 0.1 * k  # 10 s of events
        r.report("lost-sample", f"sample {k}")
    r.close()
    assert lines[:2] == ["sample 0", "sample 1 (further lost-sample events are counted)"]
    counts = lines[2:-1]
    # count lines at 1 s after counting began, then gaps of 1, 2, 4, 4 s
    assert 3 <= len(counts) <= 5 and all("more lost-sample events" in c for c in counts)
    assert lines[-1] == "100 lost-sample events in all"


def test_an_interrupted_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "out.csv"
    path.write_text("old\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(path) as f:
            f.write("half a ")
            raise KeyboardInterrupt
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]
    with atomic_write(path) as f:
        f.write("new\n")
    assert path.read_text() == "new\n"


def test_a_full_disk_names_the_file(tmp_path, monkeypatch, capsys):
    import errno

    from test_bad_input import _record

    from rtcontrol.cli import main

    rec = tmp_path / "rec.csv"
    _record(rec, n=2000)
    out = tmp_path / "est.csv"
    real = os.replace

    def full(src, dst, **kw):  # the disk fills while this file is written
        if os.fspath(dst) == str(out):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst, **kw)

    monkeypatch.setattr(os, "replace", full)
    rc = main(["estimate", "linear", "--estimator", "arx", "--data", str(rec),
               "--out", str(out)])
    monkeypatch.setattr(os, "replace", real)
    err = capsys.readouterr().err
    assert rc == 2 and err == f"error: No space left on device: {str(out)!r}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.csv"]  # no part file


_POOL = """
import os, sys, time
from rtcontrol.studies.sweeps import local_pool
pool = local_pool(2)
futures = [pool.submit(time.sleep, 600) for _ in range(2)]
time.sleep(1.0)
print(" ".join(str(p) for p in pool._processes), flush=True)
time.sleep(600)
"""


def test_pool_workers_end_when_their_parent_is_killed():
    parent = subprocess.Popen([sys.executable, "-c", _POOL], stdout=subprocess.PIPE,
                              text=True)
    pids = [int(p) for p in parent.stdout.readline().split()]
    assert len(pids) == 2
    parent.kill()  # SIGKILL: nothing runs in the parent
    parent.wait(timeout=30)
    deadline = time.monotonic() + 10
    alive = pids
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [p for p in pids if _alive(p)]
    assert not alive, f"workers {alive} outlived their parent"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (dead, not yet reaped by init) counts as ended
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True


_SIGTERM_RUN = """
import os, signal, sys, threading
import rtcontrol.loops.compiled  # imported before the signal comes
from rtcontrol.cli import main
threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGTERM)).start()
sys.exit(main(["run", "linear", "--quiet", "--set", "t_sim=0.6", "--engine", "fast",
               "--out", sys.argv[1]]))
"""


def test_sigterm_during_a_run_leaves_no_output(tmp_path):
    # long enough to be running when the signal comes (compiled: ~10 s)
    out = tmp_path / "o.csv"
    run = subprocess.run([sys.executable, "-c", _SIGTERM_RUN, str(out)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 143, run.stderr
    assert run.stderr == ("rtcontrol: stopped by SIGTERM; no output was left "
                          "half-written\n")
    assert list(tmp_path.iterdir()) == []


def test_sizes_are_capped_before_anything_is_built():
    from rtcontrol.model_parser import MAX_TEXT, parse_model
    from rtcontrol.studies.sweeps import MAX_POINTS, sweep

    with pytest.raises(ValueError, match=f"at most {MAX_TEXT} characters; got "):
        parse_model("m*ddx + " * 2000 + "c*x = u")
    grid = {"N_exc": range(1, 1001), "L": range(10, 1010)}
    with pytest.raises(ValueError, match=f"at most {MAX_POINTS} points; got 1000 x 1000"):
        sweep("linear", grid)
