"""Issue 12 census: the generated C API on invalid or non-finite input (status codes per function).
usage: python bench/census/generated_api.py ROOT   (ROOT: a generated/ folder of any checkout)"""
import sys, numpy as np, generated, warnings
warnings.filterwarnings("ignore")
root = sys.argv[1]
lib = generated.load("fatip3", root=root, out_dir=None)
P = np.array([9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264])
q0, qd0, a0 = np.radians([27.5, -53.3, 11.5]), np.array([0.1, -0.2, 0.3]), np.array([1.0, -2.0, 0.5])
def case(name, q=q0, qd=qd0, a=a0, p=P):
    x = np.column_stack([q, qd]).ravel()
    res = {"id": lib.call("id", q, qd, a, p), "fd": lib.call("fd", q, qd, a, p), "zmp": lib.call("zmp", q, qd, a, p),
           "com": lib.call("com", q, qd, p), "terms": lib.call("terms", q, qd, p), "lin": lib.call("lin", x, a, p)}
    silent = [k for k, (s, o) in res.items() if s == 0 and not all(np.all(np.isfinite(v)) for v in o)]
    ok_but_invalid = [k for k, (s, o) in res.items() if s == 0]
    codes = {k: s for k, (s, o) in res.items()}
    return name, codes, silent
def put(i, v, arr): a = arr.copy(); a[i] = v; return a
rows = [case("m3 = 0", p=put(4, 0.0, P)), case("l1 = 0", p=put(5, 0.0, P)), case("m1 = -0.5", p=put(2, -0.5, P)),
        case("g = -9.81", p=put(0, -9.81, P)), case("h = -0.01", p=put(1, -0.01, P)),
        case("NaN in q", q=put(0, np.nan, q0)), case("Inf in q", q=put(1, np.inf, q0)),
        case("-Inf in qd", qd=put(1, -np.inf, qd0)), case("NaN in qdd/tau", a=put(2, np.nan, a0)),
        case("NaN in p", p=put(3, np.nan, P)), case("Inf in p", p=put(6, np.inf, P)),
        case("qd = 1e200 (overflow)", qd=np.array([1e200, 0, 0]))]
for name, codes, silent in rows:
    print(f"CAPI | {name} | codes {codes} | OK with non-finite output in: {silent or '-'}")
