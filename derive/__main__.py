"""``python -m derive``: regenerate generated/ from derive/models.toml, or check it is up to date.

Exit codes: 0 done (or up to date), 1 ``--check`` found stale files, 2 bad model file or an output
folder that cannot be written safely (the message names the file, the model and the key, or the
files in the way), or a model file other than derive/models.toml without ``--out`` (the generated/
package holds the shipped models only).  Writing removes derive's own files of models no longer in
the model file, and says so on stderr (even with ``-q``)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .spec import SpecError, load_specs

DEFAULT_MODELS = Path(__file__).resolve().parent / "models.toml"
#: Entries of the generated/ package that are not generated code (kept, never reported).
PACKAGE_FILES = frozenset({"__init__.py", "__pycache__"})


def default_out() -> Path:
    import generated
    return generated.ROOT


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m derive", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", type=Path, default=DEFAULT_MODELS,
                    help="TOML file with one [[model]] table per model (default: %(default)s)")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: the generated/ package)")
    ap.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 naming the stale files if the output differs")
    ap.add_argument("--force", action="store_true",
                    help="write into a folder that also holds files derive did not write (they are kept: "
                         "derive never removes or overwrites a file without its stamp)")
    ap.add_argument("-q", "--quiet", action="store_true")
    args = ap.parse_args(argv)
    return run(args.models, args.out or default_out(), check=args.check, quiet=args.quiet, force=args.force)


def run(models: Path, out: Path, check: bool = False, quiet: bool = False, force: bool = False) -> int:
    from .codegen import check_generated, model_hash, planned_paths, render_all
    from .outdir import OutputError, check_tree, write_tree

    say = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    try:
        specs = load_specs(models)
    except SpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    package = Path(out).resolve() == default_out().resolve()
    if package and Path(models).resolve() != DEFAULT_MODELS:
        # generated/ is the shipped models' (derive --check, Model.load() and every stage use them):
        # writing another file's models there would remove fatip3, hoap3seg, chain4 (probe12 finding 10)
        print(f"error: --models {models}: the generated/ package holds the models of {DEFAULT_MODELS} (the "
              "shipped models every stage loads; `python -m derive --check` compares them), and writing another "
              f"model file there would remove them. Write your models into a folder of your own: "
              f"`python -m derive --models {models} --out DIR` (then Model.load(name, root=DIR), "
              "-DSTANDUP_GENERATED_DIR=DIR), or add your [[model]] tables to derive/models.toml; nothing was "
              "written", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    if check:
        report = check_generated(specs, out)
        if not package:
            report.folder, report.command = str(out), f"python -m derive --models {models} --out {out}"
        print(str(report), file=sys.stdout if report.ok else sys.stderr)
        return 0 if report.ok else 1
    allowed = PACKAGE_FILES if package else frozenset()
    try:
        check_tree(out, planned_paths(specs), force=force, allowed=allowed)    # before the slow part
        files = render_all(specs, progress=say)
        # said even with -q: files are removed (models written there before, not in this model file)
        written = write_tree(out, files, force=force, allowed=allowed,
                             on_remove=lambda note: print(f"note: {note}", file=sys.stderr, flush=True))
    except OutputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not quiet:
        for s in specs:
            print(f"{s.name}: {s.n_links} links, {s.n_params} parameters ({', '.join(s.param_names())}), "
                  f"hash {model_hash(s)[:16]}")
        print(f"wrote {len(written)} files to {out} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
