"""Write docs/api.md from the docstrings of every public name (``__all__``) of the packages.

    python docs/make_api.py          # rewrite docs/api.md
    python docs/make_api.py --check  # exit 1 if docs/api.md is out of date
"""
import importlib
import inspect
import sys
from pathlib import Path

MODULES = ["derive", "derive.spec", "derive.lagrange", "derive.casadi_model", "derive.codegen", "derive.params",
           "derive.linearize", "derive.newton_euler", "derive.ne_casadi", "generated", "humans.anthropometry", "humans.markers", "humans.autolabels", "humans.c3d", "humans.reader",
           "humans.synthetic", "humans.cohort", "humans.profiles", "humans.trc", "humans.pelvis", "humans.segment",
           "humans.likeness", "hoap3.robot", "hoap3.atomic", "hoap3.userfiles", "hoap3.files", "hoap3.fsr",
           "hoap3.signals", "hoap3.runs", "hoap3.identify", "hoap3.identifiability", "hoap3.crossval", "hoap3.export", "hoap3.controller", "hoap3.sil", "ocp.reward",
           "ocp.kl", "ocp.problem", "ocp.terms", "ocp.collocation", "ocp.interpolate", "ocp.separable", "ocp.cache", "ocp.fatrop", "ocp.riccati", "ocp.prepared", "ocp.precheck", "ocp.threads", "ocp.fatrop_lib", "ocp.baseline", "ocp.evaluate", "ocp.result", "ocp.outcome", "ocp.config_checks", "ocp.plots",
           "ocp.rollout", "sim.mjcf", "sim.closed_loop", "sim.plans", "sim.logs", "sim.robustness",
           "standup.executor", "standup.sweep"]
OUT = Path(__file__).resolve().parent / "api.md"
ROOT = OUT.parents[1]


def render() -> str:
    lines = ["# API reference", "", "Generated from the docstrings by `python docs/make_api.py`; shapes and units",
             "are in each docstring. Conventions: `docs/conventions.md`.", ""]
    for name in MODULES:
        mod = importlib.import_module(name)
        lines += [f"## `{name}`", "", inspect.cleandoc(mod.__doc__ or "").split("\n\n")[0], ""]
        for item in getattr(mod, "__all__", []):
            obj = getattr(mod, item)
            if inspect.ismodule(obj) or not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            if getattr(obj, "__module__", name) != name and name != "derive":
                continue
            try:
                sig = str(inspect.signature(obj))
            except (TypeError, ValueError):
                sig = "(...)"
            sig = sig.replace(repr(ROOT), "<project>").replace(str(ROOT), "<project>")
            if len(sig) > 160:
                sig = sig[:157] + "...)"
            doc = inspect.cleandoc(obj.__doc__ or "(no docstring)")
            lines += [f"### `{item}{sig}`", "", doc, ""]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    text = render()
    if "--check" in sys.argv:
        ok = OUT.exists() and OUT.read_text() == text
        print("docs/api.md is up to date" if ok else "docs/api.md is out of date: run python docs/make_api.py")
        sys.exit(0 if ok else 1)
    OUT.write_text(text)
    print(f"wrote {OUT}")
