"""Mutation testing of one module, in bounded time: how many small planted bugs do its tests catch?

    .venv/bin/python bench/mutation.py ocp/kl.py                         # the module's default tests
    .venv/bin/python bench/mutation.py ocp/kl.py --tests tests/test_reward_kl.py --max-seconds 600
    .venv/bin/python bench/mutation.py --list                            # the table of default selections

Runs mutmut 3.8 (``pip install -e '.[mutation]'``) on a throw-away copy of the project in a temporary
folder: the working tree is never written to (mutmut itself writes its mutated copies under
``mutants/`` of wherever it runs, and its configuration must sit in that folder's pyproject.toml,
so it runs in the copy).  The copy sees the shared data folder through a symbolic link, so the
tests that need ``../shared`` run as they do here.

Every mutant runs the whole test selection (stopping at its first failure); ``--per-function`` uses
mutmut's own map of which tests execute which function instead (faster, but blind to tests that reach
a function through a module-scoped fixture: see _DRIVER below).

Prints killed / survived / timeout / no tests / not checked, the score and every surviving mutant (its
name, line and diff).  Score = (killed + timeout) / (mutants checked): a timeout means the planted
bug made the tests hang, which a test run would notice too.  A mutant no selected test executes
("no tests") counts as surviving.  With ``--max-seconds`` the run is interrupted when the time is
up; mutants not reached are reported as "not checked" and left out of the score, which says so.
Mutants judged equivalent (no test can tell them from the original) are listed in docs/testing.md
with a reason each; the score printed here counts them as survivors.

A large module (ocp/collocation.py has ~2000 mutants) can be scored on a seeded random sample:
``--sample 300 --seed 0`` checks 300 mutants drawn at random and prints the score with its 95 %
(Wilson) interval; a run cut by ``--max-seconds`` instead covers the first mutants in source order.

Tests used here must not keep objects built by the module under test in module-level variables:
the forked workers reuse the imported test modules, so such an object would have been built by the
unmutated code (use a module-scoped fixture).

Not part of the default test run: the score is a benchmark figure (docs/testing.md).
Exit codes: 0 done (whatever the score), 2 bad arguments or mutmut missing, 1 mutmut failed.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# each core module and the tests that are meant to catch its bugs (kept fast: mutmut reruns the
# tests that execute a mutated function once per mutant of it)
DEFAULT_TESTS = {
    "derive/lagrange.py": ["tests/test_derive_symbolic.py"],    # scored with -k "not n4 and not n5" (faster)
    "ocp/kl.py": ["tests/test_reward_kl.py"],
    "ocp/reward.py": ["tests/test_reward_kl.py"],
    "ocp/collocation.py": ["tests/test_collocation.py"],
    "hoap3/fsr.py": ["tests/test_hoap3_files.py"],
    "hoap3/files.py": ["tests/test_hoap3_files.py", "tests/test_properties_readers.py"],
    "hoap3/export.py": ["tests/test_export.py"],
    "humans/reader.py": ["tests/test_humans.py", "tests/test_properties_readers.py"],
}

# copied into the throw-away project: everything the tests may read, nothing heavy or private
_IGNORE = shutil.ignore_patterns(".git", ".venv", "mutants", "runs", "out", "__pycache__", "*.egg-info",
                                 ".pytest_cache", ".partial-*", "*.so", "*.o", ".hypothesis")
_STATUS = ("killed", "survived", "timeout", "no tests", "suspicious", "skipped", "segfault",
           "caught by type check", "not checked")


def _fail(msg: str, code: int = 2) -> "NoReturn":  # noqa: F821
    print(f"mutation: {msg}", file=sys.stderr)
    raise SystemExit(code)


def _mutmut_exe() -> str:
    for cand in (Path(sys.executable).parent / "mutmut", shutil.which("mutmut")):
        if cand and Path(cand).is_file():
            return str(cand)
    _fail("mutmut is not installed in this environment: pip install -e '.[mutation]' (mutmut 3.8)")


def _packages() -> list[str]:
    """Top-level Python packages of the project (folders with an __init__.py)."""
    return sorted(p.parent.name for p in ROOT.glob("*/__init__.py"))


def _toml_list(xs) -> str:
    return "[" + ", ".join(json.dumps(str(x)) for x in xs) + "]"


def prepare_copy(dest: Path, module: str, tests: list[str]) -> Path:
    """The project copied to ``dest/standup`` with a [tool.mutmut] section for ``module``."""
    proj = dest / "standup"
    shutil.copytree(ROOT, proj, ignore=_IGNORE, symlinks=True)
    shared = ROOT.parent / "shared"
    if shared.is_dir():
        # the tests find the data at <their root>/../shared; mutmut runs them from proj/mutants/
        for link in (proj / "shared", dest / "shared"):
            link.symlink_to(shared, target_is_directory=True)
    also = [p.name for p in proj.iterdir() if p.name not in _packages() and p.name not in ("shared", "tests")
            and not p.name.startswith(".") and p.name != "pyproject.toml"]
    cfg = ("\n[tool.mutmut]\n"
           f"source_paths = {_toml_list(_packages())}\n"
           f"only_mutate = {_toml_list([module])}\n"
           f"also_copy = {_toml_list(sorted(also))}\n"
           f"pytest_add_cli_args = {_toml_list(['-p', 'no:cacheprovider', '-W', 'ignore::DeprecationWarning'])}\n"
           f"pytest_add_cli_args_test_selection = {_toml_list(tests)}\n"
           "mutate_only_covered_lines = false\n"
           "use_git_change_detection = false\n")
    py = proj / "pyproject.toml"
    text = py.read_text()
    if "[tool.mutmut]" in text:
        _fail("pyproject.toml already has a [tool.mutmut] section; remove it (this script writes its own)")
    py.write_text(text + cfg)
    return proj


# mutmut runs, for each mutant, only the tests it saw execute the mutated function; it attributes a
# call to the test in whose teardown it looks, so a function called while a module-scoped fixture is
# built counts for the first test using the fixture only, and a mutant there that a later test would
# catch "survives".  By default every mutant therefore runs the whole selection (still stopping at
# the first failure, -x): the driver widens mutmut's map from functions to tests after collecting it.
_DRIVER = """
import os
import sys
import mutmut.__main__ as mm

if not (hasattr(mm, "collect_or_load_stats") and hasattr(mm, "state") and hasattr(mm, "cli")):
    sys.exit("mutation: this mutmut lacks the internals bench/mutation.py drives; install mutmut 3.8 "
             "(pip install -e '.[mutation]')")
_collect = mm.collect_or_load_stats


class _FastestFirst(set):
    # a set of test ids that iterates the quickest tests first: with -x a mutant stops at its first
    # failing test, so the cheap unit tests catch most mutants before a long solve runs

    def __iter__(self):
        took = mm.state().duration_by_test
        return iter(sorted(set.__iter__(self), key=lambda t: (took.get(t, 0.0), t)))


def _widened(runner, **kw):
    _collect(runner, **kw)
    by_fn = mm.state().tests_by_mangled_function_name
    every = set().union(*by_fn.values()) if by_fn else set()
    for name in list(by_fn):
        by_fn[name] = _FastestFirst(every)


if os.environ.get("STANDUP_MUTATION_WHOLE_SELECTION") == "1":
    mm.collect_or_load_stats = _widened
mm.cli(sys.argv[1:])
"""
_NO_SUCH_MUTANT = "standup_mutation_generate_only"   # phase 1 of --sample: generate, collect, run nothing


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k / n (a sample's kill rate)."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / (1 + z * z / n)
    return c - h, c + h


def _run_bounded(cmd, cwd: Path, max_seconds: float | None, log, whole: bool) -> tuple[int, bool]:
    """Run ``cmd`` in its own process group; on time-out interrupt it (mutmut saves what it has)."""
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONDONTWRITEBYTECODE": "1",
           "STANDUP_MUTATION_WHOLE_SELECTION": "1" if whole else "0"}
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        return proc.wait(timeout=max_seconds), False
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        return proc.returncode, True


def collect(proj: Path, exe: str, module: str) -> dict[str, str]:
    """mutant name -> status, for the mutants of ``module``."""
    out = subprocess.run([exe, "results", "--all", "true"], cwd=proj, capture_output=True, text=True)
    # mutmut names a package's __init__.py mutants after the package ("ocp.x_f__mutmut_1", not "ocp.__init__.")
    stem = (module[:-len("/__init__.py")] if module.endswith("/__init__.py") else module[:-3]).replace("/", ".") + "."
    res = {}
    for line in out.stdout.splitlines():
        m = re.match(r"\s*(\S+): (.+?)\s*$", line)
        if m and m.group(1).startswith(stem):
            res[m.group(1)] = m.group(2)
    return res


def _line_of(diff: str, src: list[str]) -> str:
    """The source line number of a mutant, from the first removed line of its diff."""
    for line in diff.splitlines():
        if line.startswith("-") and not line.startswith("---"):
            body = line[1:].strip()
            hits = [i + 1 for i, s in enumerate(src) if s.strip() == body]
            return ",".join(map(str, hits[:3])) if hits else "?"
    return "?"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("module", nargs="?", help="module file, e.g. ocp/kl.py")
    ap.add_argument("--tests", nargs="+", help="test files or node ids (default: the module's row of the table)")
    ap.add_argument("--max-seconds", type=float, default=None, help="stop after this many seconds")
    ap.add_argument("--jobs", type=int, default=1, help="parallel mutant workers (default 1: a shared machine)")
    ap.add_argument("--per-function", action="store_true",
                    help="run for each mutant only the tests mutmut saw execute its function (faster; misses "
                         "tests that reach it through a module-scoped fixture); default: the whole selection")
    ap.add_argument("--sample", type=int, default=None,
                    help="check only a seeded random sample of this many mutants (a large module in bounded "
                         "time); the score is then an estimate, printed with its 95 %% interval")
    ap.add_argument("--seed", type=int, default=0, help="seed of --sample (default 0)")
    ap.add_argument("--mutants", nargs="+", metavar="GLOB",
                    help="check only the mutants whose names match, e.g. '*solve__mutmut_*' (one function)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary project (its path is printed)")
    ap.add_argument("--json", type=Path, help="also write the counts and survivors to this JSON file")
    ap.add_argument("--list", action="store_true", help="print the table of default test selections")
    a = ap.parse_args(argv)
    if a.list:
        for mod, tests in DEFAULT_TESTS.items():
            print(f"{mod:24s} {' '.join(tests)}")
        return 0
    if not a.module:
        _fail("give a module (e.g. ocp/kl.py) or --list")
    module = Path(a.module).as_posix().removeprefix("./")
    if not (ROOT / module).is_file() or not module.endswith(".py"):
        _fail(f"module {a.module!r}: no such Python file under {ROOT}")
    tests = a.tests or DEFAULT_TESTS.get(module)
    if not tests:
        _fail(f"module {module}: not in the table of default tests; pass --tests")
    for t in tests:
        if not (ROOT / t.split("::")[0]).exists():
            _fail(f"--tests {t}: no such test file under {ROOT}")
    if a.max_seconds is not None and not a.max_seconds > 0:
        _fail(f"--max-seconds {a.max_seconds}: must be > 0")
    if a.sample is not None and a.mutants:
        _fail("--sample and --mutants: choose one")
    if a.sample is not None and not a.sample >= 1:
        _fail(f"--sample {a.sample}: must be >= 1")
    if not a.jobs >= 1:
        _fail(f"--jobs {a.jobs}: must be >= 1")
    exe = _mutmut_exe()

    tmp = Path(tempfile.mkdtemp(prefix="standup-mutation-"))
    try:
        proj = prepare_copy(tmp, module, list(tests))
        t0 = time.perf_counter()
        log_path = tmp / "mutmut.log"
        driver = tmp / "mutmut_driver.py"
        driver.write_text(_DRIVER)
        cmd = [sys.executable, str(driver), "run", "--max-children", str(a.jobs)]
        sampled = None
        with open(log_path, "w") as log:
            if a.sample:
                # phase 1: mutants and the test map only (mutmut stops: no mutant has this name)
                _run_bounded(cmd + [_NO_SUCH_MUTANT], proj, a.max_seconds, log, not a.per_function)
                names = sorted(collect(proj, exe, module))
                if not names:
                    print(log_path.read_text(errors="replace")[-3000:])
                    _fail(f"mutmut generated no mutants for {module}; its log is above", 1)
                sampled = random.Random(a.seed).sample(names, min(a.sample, len(names)))
                left = None if a.max_seconds is None else max(1.0, a.max_seconds - (time.perf_counter() - t0))
                rc, timed_out = _run_bounded(cmd + sorted(sampled), proj, left, log, not a.per_function)
            else:
                rc, timed_out = _run_bounded(cmd + list(a.mutants or []), proj, a.max_seconds, log,
                                             not a.per_function)
        wall = time.perf_counter() - t0
        status = collect(proj, exe, module)
        if not status:
            tail = log_path.read_text(errors="replace")[-3000:]
            print(tail)
            _fail(f"mutmut produced no results for {module} (exit {rc}); its log is above", 1)
        counts = {k: 0 for k in _STATUS}
        for st in status.values():
            counts[st if st in counts else "not checked"] += 1
        checked = sum(v for k, v in counts.items() if k != "not checked")
        killed = counts["killed"] + counts["timeout"]
        src = (ROOT / module).read_text().splitlines()
        survivors = []
        def order(name):
            func, _, num = name.rpartition("__mutmut_")
            return func, int(num) if num.isdigit() else 0

        for name in sorted(status, key=order):
            st = status[name]
            if st in ("survived", "no tests", "suspicious"):
                diff = subprocess.run([exe, "show", name], cwd=proj, capture_output=True, text=True).stdout
                body = "\n".join(line for line in diff.splitlines()[1:] if line.startswith(("+", "-", "@"))
                                 and not line.startswith(("+++", "---")))
                survivors.append({"name": name, "status": st, "line": _line_of(diff, src), "diff": body})
        shared = "linked" if (proj / "shared").exists() else "absent: the tests that need it skipped"
        mode = "tests per function" if a.per_function else "whole selection per mutant"
        print(f"module {module}  tests {' '.join(tests)}  ({wall:.0f} s, {a.jobs} worker(s), {mode}; "
              f"../shared {shared})")
        print("  " + "  ".join(f"{k} {v}" for k, v in counts.items() if v or k in ("killed", "survived", "timeout")))
        print(f"  total {len(status)}")
        score = killed / checked if checked else float("nan")
        if sampled is not None:
            lo, hi = _wilson(killed, checked)
            note = (f" (a seeded sample of {len(sampled)} of {len(status)} mutants, seed {a.seed}"
                    + (", time up before the end" if timed_out else "")
                    + f"; 95 % interval {100 * lo:.1f} .. {100 * hi:.1f} %)")
        elif a.mutants:
            note = f" (the mutants matching {' '.join(a.mutants)} only)"
        elif counts["not checked"]:
            note = (f" (partial: time up; {counts['not checked']} not checked, the rest of the file after the "
                    f"checked ones in source order)")
        else:
            note = ""
        print(f"  score {killed} / {checked} = {100 * score:.1f} %{note}")
        for s in survivors:
            print(f"\n# {s['name']} ({s['status']}), line {s['line']}\n{s['diff']}")
        if a.json:
            tmpj = a.json.with_name(f".{a.json.name}.tmp")
            tmpj.write_text(json.dumps({"module": module, "tests": list(tests), "counts": counts, "total": len(status),
                                        "score": score, "wall_s": wall, "timed_out": timed_out, "whole_selection": not a.per_function,
                                        "sample": len(sampled) if sampled is not None else None, "seed": a.seed,
                                        "survivors": survivors, "status": status}, indent=1))
            os.replace(tmpj, a.json)
        if rc not in (0, None) and not timed_out and not counts["killed"]:
            print(log_path.read_text(errors="replace")[-3000:])
            _fail(f"mutmut exited with {rc}", 1)
        return 0
    finally:
        if a.keep:
            print(f"\nkept: {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
