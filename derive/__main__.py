"""``python -m derive``: regenerate generated/ from derive/models.toml, or check it is up to date."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .spec import SpecError, load_specs

DEFAULT_MODELS = Path(__file__).resolve().parent / "models.toml"


def default_out() -> Path:
    import generated
    return generated.ROOT


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m derive", description=__doc__)
    ap.add_argument("--models", type=Path, default=DEFAULT_MODELS,
                    help="TOML file with one [[model]] table per model (default: %(default)s)")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: the generated/ package)")
    ap.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 naming the stale files if the output differs")
    ap.add_argument("-q", "--quiet", action="store_true")
    args = ap.parse_args(argv)
    return run(args.models, args.out or default_out(), check=args.check, quiet=args.quiet)


def run(models: Path, out: Path, check: bool = False, quiet: bool = False) -> int:
    from .codegen import check_generated, model_hash, write_generated

    try:
        specs = load_specs(models)
    except SpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    if check:
        report = check_generated(specs, out)
        print(str(report), file=sys.stdout if report.ok else sys.stderr)
        return 0 if report.ok else 1
    written = write_generated(specs, out)
    if not quiet:
        for s in specs:
            print(f"{s.name}: {s.n_links} links, {s.n_params} parameters ({', '.join(s.param_names())}), "
                  f"hash {model_hash(s)[:16]}")
        print(f"wrote {len(written)} files to {out} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
