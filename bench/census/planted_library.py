"""Issue 12 census: a library planted in the old shared build folder (<tmp>/standup-build) is never loaded.
usage: python bench/census/planted_library.py"""
import os, sys, subprocess, tempfile
from pathlib import Path
base = Path(tempfile.mkdtemp(prefix="h2plant-"))
tempfile.tempdir = str(base)          # the "shared" temp folder of this experiment (not the real /tmp)
os.environ["XDG_CACHE_HOME"] = str(base / "xdg")
import generated
print("module from", generated.__file__)
real = generated.build_shared("fatip3")
marker = base / "planted-ran"
src = base / "plant.c"
src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void p(void){FILE*f=fopen("%s","w");if(f)fclose(f);}\n'
               'int fatip3_check_params(const double *p){(void)p;return -1;}\n' % marker)
shared = base / "standup-build"; shared.mkdir(exist_ok=True); os.chmod(shared, 0o777)
victim = shared / real.name
subprocess.run(["gcc", "-shared", "-fPIC", str(src), "-o", str(victim)], check=True)
os.chmod(victim, 0o777)
if False:
    real.unlink(missing_ok=True)
try:
    lib = generated.load("fatip3")
    print("loaded", lib.lib._name)
except Exception as exc:
    print("refused:", type(exc).__name__, exc)
print("planted constructor ran:", marker.exists())
