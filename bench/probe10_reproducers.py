"""Probe 10's longer reproducers (real processes; tests/test_probe10.py has the quick, deterministic cases).

    python bench/probe10_reproducers.py race [SECONDS]   # one process building and loading a small library
                                                         # in a loop, two others clearing the cache: builds
                                                         # that lost their library (finding 6), clears
                                                         # that crashed (finding 5)
    python bench/probe10_reproducers.py same [RUNS]       # 3 threads solving one structure on one StandupOCP
                                                         # (ipopt, fatrop, riccati): crashes / hangs (finding 0)
    python bench/probe10_reproducers.py identify         # `standup identify` on the shared data twice with
                                                         # an empty cache each time, then two at once on one
                                                         # empty cache: results.json's numbers compared
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = "import sys; from standup.cli import main; sys.exit(main(sys.argv[1:]))"


def _race_worker(role: str, folder: Path, seconds: float) -> None:
    import casadi as ca
    from ocp.cache import clear, compiled_library
    from ocp.fatrop_lib import _Generator
    stop = time.time() + seconds
    if role == "clear":
        n, errors = 0, {}
        while time.time() < stop:
            try:
                clear(folder)
                n += 1
            except Exception as exc:        # noqa: BLE001 - counted (finding 5: a file another clear removed)
                errors[type(exc).__name__] = errors.get(type(exc).__name__, 0) + 1
        print(json.dumps({"clears": n, "errors": errors}))
        return
    x = ca.SX.sym("x", 2)
    fn = ca.Function("probe10_race", [x], [ca.sin(x[0]) * x[1]])
    counts = {"loaded": 0, "load_failed": 0, "no_library": 0}
    reasons = set()
    while time.time() < stop:
        lib, why = compiled_library(None, folder, make_solver=lambda: _Generator([fn]),
                                    key_parts=[fn.serialize(), "probe10_race"])
        if lib is None:
            counts["no_library"] += 1
            reasons.add(why[:200])
            continue
        try:
            f = ca.external(fn.name(), str(lib))
            assert abs(float(f([1.0, 2.0])) - 2 * math.sin(1.0)) < 1e-12
            counts["loaded"] += 1
        except Exception as exc:           # noqa: BLE001 - counted
            counts["load_failed"] += 1
            reasons.add(f"{type(exc).__name__}: {str(exc)[:200]}")
    print(json.dumps({**counts, "reasons": sorted(reasons)}))


def race(seconds: float = 8.0) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "cache"
        folder.mkdir()
        args = [sys.executable, __file__, "_worker"]
        clearers = [subprocess.Popen([*args, "clear", str(folder), str(seconds)], stdout=subprocess.PIPE, text=True)
                    for _ in range(2)]
        builder = subprocess.run([*args, "build", str(folder), str(seconds)], capture_output=True, text=True,
                                 timeout=seconds + 120)
        got = {"builder": json.loads(builder.stdout),
               "clearers": [json.loads(c.communicate(timeout=seconds + 120)[0]) for c in clearers]}
    print(json.dumps(got, indent=1))
    return got


def _numbers(obj, prefix=""):
    """The numbers of a JSON document by path (wall times and run folders left out)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if any(w in k for w in ("time", "wall", "dir", "path", "version", "date")):
                continue
            yield from _numbers(v, f"{prefix}/{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numbers(v, f"{prefix}[{i}]")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield prefix, obj


def _identify(runs: Path, cache: Path, wait: bool = True):
    env = {**os.environ, "STANDUP_CACHE_DIR": str(cache)}
    p = subprocess.Popen([sys.executable, "-c", CLI, "identify", "--runs", str(runs)], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return p.communicate(timeout=900) + (p.returncode,) if wait else p


def _results(runs: Path) -> dict:
    (run,) = [d for d in runs.iterdir() if d.is_dir()]
    return dict(_numbers(json.loads((run / "results.json").read_text())))


def identify() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        got = []
        for i in range(2):                                      # an empty cache each time
            t0 = time.perf_counter()
            out, err, rc = _identify(tmp / f"runs{i}", tmp / f"cache{i}")
            assert rc == 0, err[-2000:]
            got.append(_results(tmp / f"runs{i}"))
            print(f"standup identify #{i + 1} (empty cache): {time.perf_counter() - t0:.1f} s, "
                  f"{len(list((tmp / f'cache{i}').glob('*.so')))} libraries")
        t0 = time.perf_counter()
        procs = [_identify(tmp / f"both{i}", tmp / "shared_cache", wait=False) for i in range(2)]
        for i, p in enumerate(procs):                            # two at once, one empty cache
            out, err = p.communicate(timeout=900)
            assert p.returncode == 0, err[-2000:]
            got.append(_results(tmp / f"both{i}"))
        print(f"two at once on one empty cache: {time.perf_counter() - t0:.1f} s, "
              f"{len(list((tmp / 'shared_cache').glob('*.so')))} libraries")
    diffs = {k: [g.get(k) for g in got] for k in got[0] if any(g.get(k) != got[0][k] for g in got[1:])}
    print(f"{len(got[0])} numbers in results.json; differing between the 4 runs: {len(diffs)}")
    for k, v in list(diffs.items())[:20]:
        print(f"  {k}: {v}")
    return diffs


SAME = """
import sys, threading, numpy as np
from ocp.collocation import OCPConfig, StandupOCP
from ocp.problem import hoap3_problem
s = np.linspace(0, 1, 41)
p = hoap3_problem(s, 0.45 + 0.15 * np.sin(np.pi * s) ** 2)
ocp = StandupOCP(OCPConfig(n_intervals=6, solver=sys.argv[1]))
want = ocp.solve(p, verify=False)
bar, bad = threading.Barrier(3), []
def run():
    bar.wait()
    for _ in range(3):
        r = ocp.solve(p, verify=False)
        if abs(r.kl - want.kl) > 1e-9 * abs(want.kl) or r.nit != want.nit:
            bad.append((r.kl, r.nit))
ts = [threading.Thread(target=run) for _ in range(3)]
[t.start() for t in ts]
[t.join() for t in ts]
print("bad", len(bad))
"""


def same(runs: int = 3) -> dict:
    """Each solver: how the runs of SAME ended (ok, wrong answers, a signal, a hang)."""
    got = {}
    for solver in ("ipopt", "fatrop", "riccati"):
        outcomes = []
        for _ in range(runs):
            try:
                r = subprocess.run([sys.executable, "-c", SAME, solver], capture_output=True, text=True, cwd=ROOT,
                                   timeout=120)
                outcomes.append("ok" if r.returncode == 0 and "bad 0" in r.stdout else
                                f"rc {r.returncode} {r.stdout.strip()[-40:]}")
            except subprocess.TimeoutExpired:
                outcomes.append("hang (120 s)")
        got[solver] = outcomes
        print(f"{solver}: {outcomes}")
    return got


if __name__ == "__main__":
    if sys.argv[1] == "_worker":
        _race_worker(sys.argv[2], Path(sys.argv[3]), float(sys.argv[4]))
    elif sys.argv[1] == "race":
        race(float(sys.argv[2]) if len(sys.argv) > 2 else 8.0)
    elif sys.argv[1] == "same":
        same(int(sys.argv[2]) if len(sys.argv) > 2 else 3)
    elif sys.argv[1] == "identify":
        identify()
    else:
        sys.exit(__doc__)
