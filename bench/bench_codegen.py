"""Speed and size of the generated C, old (Lagrange) and new (Newton-Euler) forms in one run (issue 15).

    .venv/bin/python bench/bench_codegen.py [--quick] [--opt -O2|-O3] [--rounds R] [--calls C]
    .venv/bin/python bench/bench_codegen.py --combined [--opt ..] [--rounds R]   # only item 1, new form
    .venv/bin/python bench/bench_codegen.py --instructions [--opt ..]   # the same, counted (valgrind)
    .venv/bin/python bench/bench_codegen.py --models      # only item 3

1. Per call, in a plain C loop (bench/c/bench_model.c, compiled with gcc ``--opt``, default -O2):
   inverse dynamics + ZMP, and forward dynamics, for chains of N = 2..8 links with point masses and
   with 2-D COM offsets and inertias, each generated twice, by the old generator (SymPy Lagrangian
   through CasADi's code generator, :func:`derive.codegen.render_model_lagrange`) and the new one
   (:func:`derive.codegen.render_model`), plus the committed fatip3.  The two binaries of a chain run
   alternately, ``--rounds`` times (default 11) of 3 repeats each; medians over all repeats and their
   ratio new / old (and the best single repeat of each: less sensitive to the machine's load).  Size:
   the generated .c files [KiB].  In each binary, and in each repeat, the same states also go through
   the combined call ``sm_id_zmp`` (one kernel for both: sin/cos and the kinematics once, the checks
   once): "separate -> combined" is that against the two calls, medians and their ratio, same binary,
   same run.  ``--combined``: only the new form's separate vs combined (no SymPy: a quick run).
   ``--instructions``: the same pairs as instructions per call (valgrind's callgrind, inclusive counts
   of the public functions over 2000 calls): independent of the machine's load.
2. Derive + generate time (``render_model``) of both forms, N = 2..8, median of 3 (``--quick``: 1).
3. The shipped models (derive/models.toml), each in a fresh process: render_model's time and the
   whole process (interpreter and imports included), median of 5.
Every public function checks its inputs and outputs (the status codes of docs/codegen.md); those
checks are inside the per-call figures.  The machine is shared and noisy: compare the ratios.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import generated  # noqa: E402
from derive import ModelSpec, load_specs  # noqa: E402
from derive.codegen import render_model, render_model_lagrange  # noqa: E402

BENCH_C = ROOT / "bench" / "c" / "bench_model.c"
#: Parameter values of the benchmark chains, by kind (valid for every layout).
VALUES = {"g": 9.80665, "h": 0.04, "m": 1.0, "l": 0.3, "c": 0.15, "d": 0.01, "I": 0.01}
FATIP3_P = [9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264]


def bench_params(spec: ModelSpec) -> list[float]:
    return [VALUES[name.split("_")[0]] for name in spec.param_names()]


def write_files(files: dict, out: Path) -> None:
    for rel, text in files.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text(text)


def build(name: str, root: Path, exe: Path, opt: str) -> Path:
    d = root / name
    subprocess.run(["gcc", *generated.STRICT_CFLAGS, opt, f"-I{d}", str(BENCH_C), str(d / f"{name}.c"),
                    str(d / f"{name}_casadi.c"), "-o", str(exe), "-lm"], check=True)
    return exe


def c_size(files: dict) -> float:
    return sum(len(v.encode()) for k, v in files.items() if k.endswith(".c")) / 1024


#: what bench_model prints per repeat, in order: id + zmp (two calls), forward dynamics, id_zmp (one call)
_COLUMNS = ("sep", "fd", "both")


def alternate(exes: dict, p: list[float], rounds: int, calls: int) -> dict:
    """{label: (median id+zmp ns, median fd ns, best id+zmp, best fd, median id_zmp ns, best id_zmp)}: the
    binaries run in turn, ``rounds`` x 3 repeats."""
    res = {k: {c: [] for c in _COLUMNS} for k in exes}
    for _ in range(rounds):
        for label, exe in exes.items():
            out = subprocess.run([str(exe), str(calls), "3", *map(repr, p)], capture_output=True, text=True,
                                 check=True, timeout=300).stdout
            for line in out.splitlines():
                for c, v in zip(_COLUMNS, line.split(), strict=True):
                    res[label][c].append(float(v))
    med, best = statistics.median, min
    return {k: (med(r["sep"]), med(r["fd"]), best(r["sep"]), best(r["fd"]), med(r["both"]), best(r["both"]))
            for k, r in res.items()}


def bench_calls(ns, opt: str, rounds: int, calls: int, old: bool = True) -> list[dict]:
    """Item 1; ``old``: also the Lagrangian form (else only the new form's separate vs combined)."""
    rows = []
    forms = (("old", render_model_lagrange), ("new", render_model)) if old else (("new", render_model),)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        exes = {"new": build("fatip3", generated.ROOT, tmp / "fatip3_new", opt)}
        if old:
            exes = {"old": build("fatip3", _old_fatip3(tmp), tmp / "fatip3_old", opt), **exes}
        t = alternate(exes, FATIP3_P, rounds, calls)
        rows.append(_row("fatip3 (committed)", 3, t, None, None))
        for full in (False, True):
            for n in ns:
                spec = ModelSpec(name=f"chain{n}{'full' if full else 'pm'}", n_links=n, com_offset=full, inertia=full)
                sizes = {"old": None}
                for form, render in forms:
                    files = render(spec)
                    write_files(files, tmp / form)
                    sizes[form] = c_size(files)
                    exes[form] = build(spec.name, tmp / form, tmp / f"{spec.name}_{form}", opt)
                t = alternate(exes, bench_params(spec), rounds, max(calls // n, 2000))
                rows.append(_row(f"N = {n} {'offsets + inertias' if full else 'point masses'}", n, t,
                                 sizes["old"], sizes["new"]))
    return rows


def _callgrind(exe: Path, p: list[float], prefix: str, calls: int = 2000) -> dict:
    """Instructions per call of ``prefix`` + inverse_dynamics, zmp and id_zmp (inclusive, callgrind)."""
    import re
    out = exe.with_suffix(".callgrind")
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(exe), str(calls), "1",
                    *map(repr, p)], capture_output=True, check=True, timeout=600)
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)], capture_output=True, text=True,
                          check=True).stdout
    counts = {}
    for key in ("inverse_dynamics", "zmp", "id_zmp"):
        m = re.search(rf"^\s*([\d,]+) .*:{prefix}_{key} \[", text, re.M)
        if m is None:
            raise RuntimeError(f"callgrind_annotate lists no {prefix}_{key}")
        counts[key] = int(m.group(1).replace(",", "")) / calls
    return counts


def bench_instructions(ns, opt: str) -> None:
    import shutil
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        raise SystemExit("--instructions needs valgrind (apt: valgrind)")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        chains = [("fatip3 (committed)", "fatip3", generated.ROOT, FATIP3_P)]
        for full in (False, True):
            for n in ns:
                spec = ModelSpec(name=f"chain{n}{'full' if full else 'pm'}", n_links=n, com_offset=full, inertia=full)
                write_files(render_model(spec), tmp)
                chains.append((f"N = {n} {'offsets + inertias' if full else 'point masses'}", spec.name, tmp,
                               bench_params(spec)))
        for label, name, root, p in chains:
            c = _callgrind(build(name, root, tmp / f"{name}_exe", opt), p, name)
            sep = c["inverse_dynamics"] + c["zmp"]
            print(f"  {label:28s} instructions per call: separate {c['inverse_dynamics']:.0f} + {c['zmp']:.0f} = "
                  f"{sep:.0f} -> combined {c['id_zmp']:.0f} ({c['id_zmp'] / sep:.2f}x)", flush=True)


def _old_fatip3(tmp: Path) -> Path:
    spec = {s.name: s for s in load_specs(ROOT / "derive" / "models.toml")}["fatip3"]
    write_files(render_model_lagrange(spec), tmp / "old_fatip3")
    return tmp / "old_fatip3"


def _row(label, n, t, size_old, size_new) -> dict:
    row = {"label": label, "n": n, "old": t.get("old"), "new": t["new"], "size_old": size_old, "size_new": size_new}
    w = t["new"]
    combined = (f"separate -> combined {w[0]:6.1f} -> {w[4]:6.1f} ns ({w[4] / w[0]:.2f}x; "
                f"best {w[2]:6.1f} -> {w[5]:6.1f})")
    if "old" not in t:
        size = f"   {size_new:6.1f} KiB" if size_new is not None else ""
        print(f"  {label:28s} {combined}{size}", flush=True)
        return row
    size = f"{size_old:7.1f} -> {size_new:6.1f} KiB" if size_old is not None else " " * 22
    o = t["old"]
    print(f"  {label:28s} id+zmp {o[0]:7.1f} -> {w[0]:6.1f} ns ({w[0] / o[0]:.2f}x; best {o[2]:6.1f} -> {w[2]:6.1f})"
          f"   fd {o[1]:7.1f} -> {w[1]:6.1f} ns ({w[1] / o[1]:.2f}x; best {o[3]:6.1f} -> {w[3]:6.1f})   {size}"
          f"   new {combined}", flush=True)
    return row


def bench_generation(ns, repeats: int) -> None:
    for full in (False, True):
        print(f"  {'offsets + inertias' if full else 'point masses'}:")
        for n in ns:
            spec = ModelSpec(name=f"chain{n}", n_links=n, com_offset=full, inertia=full)
            line = []
            for form, render in (("old", render_model_lagrange), ("new", render_model)):
                times = []
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    files = render(spec)
                    times.append(time.perf_counter() - t0)
                line.append(f"{form} {statistics.median(times):6.2f} s {c_size(files):6.1f} KiB")
            print(f"    N = {n}: " + ",  ".join(line), flush=True)


_FRESH = """
import time, sys
t0 = time.perf_counter()
from derive import load_specs
from derive.codegen import render_model
t1 = time.perf_counter()
spec = {s.name: s for s in load_specs(sys.argv[1])}[sys.argv[2]]
render_model(spec)
print(time.perf_counter() - t1, t1 - t0)
"""


def bench_models(names, repeats: int) -> None:
    for name in names:
        inside, whole = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = subprocess.run([sys.executable, "-c", _FRESH, str(ROOT / "derive/models.toml"), name],
                                 capture_output=True, text=True, check=True, cwd=ROOT, timeout=300)
            whole.append(time.perf_counter() - t0)
            inside.append(float(res.stdout.split()[0]))
        print(f"  {name:9s} derive + generate {statistics.median(inside):5.2f} s (whole process, imports included: "
              f"{statistics.median(whole):5.2f} s), median of {repeats} fresh processes", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="N = 2, 3, 5, 8 only, fewer rounds and repeats")
    ap.add_argument("--models", action="store_true", help="only item 3: the shipped models in fresh processes")
    ap.add_argument("--combined", action="store_true",
                    help="only item 1, new form: id + zmp (two calls) against id_zmp (one call), N = 2..8")
    ap.add_argument("--instructions", action="store_true",
                    help="as --combined, counted in instructions per call by valgrind's callgrind")
    ap.add_argument("--opt", default="-O2", choices=["-O2", "-O3"])
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--calls", type=int, default=200000, help="calls per repeat for N = 1 (divided by N)")
    args = ap.parse_args()
    shipped = [s.name for s in load_specs(ROOT / "derive/models.toml")]
    if args.models:
        bench_models(shipped, 5)
        return
    ns = [2, 3, 5, 8] if args.quick else list(range(2, 9))
    rounds = args.rounds or (5 if args.quick else 11)
    if args.instructions:
        print(f"instructions per call, gcc {args.opt}, Newton-Euler form (valgrind --tool=callgrind):")
        bench_instructions(ns, args.opt)
        return
    if args.combined:
        print(f"per call, gcc {args.opt}, Newton-Euler form: inverse dynamics + ZMP as two calls (separate) and "
              f"as id_zmp (combined), same binary, medians of {rounds} x 3 repeats; C size:")
        bench_calls(ns, args.opt, rounds, args.calls, old=False)
        return
    print(f"per call, gcc {args.opt}, old (Lagrange, CasADi codegen) -> new (Newton-Euler), medians of {rounds} x 3 "
          "alternating repeats; C size old -> new:")
    bench_calls(ns, args.opt, rounds, args.calls)
    print("derive + generate (render_model), median of repeats:")
    bench_generation(ns, 1 if args.quick else 3)
    print("derive + generate of the shipped models:")
    bench_models(shipped, 3 if args.quick else 5)


if __name__ == "__main__":
    main()
