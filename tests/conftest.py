import functools
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

# Hypothesis: one switch for every property test. "ci" (default): few derandomised examples, the same
# every run; HYPOTHESIS_PROFILE=deep: many random ones. A test that wants more examples than the
# profile's in "ci" asks for PROPERTY_EXAMPLES(n).
_HYP = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.register_profile("ci", max_examples=30, derandomize=True, **_HYP)
settings.register_profile("deep", max_examples=1000, **_HYP)
HYPOTHESIS_PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
if HYPOTHESIS_PROFILE not in ("ci", "deep"):
    raise pytest.UsageError(f"HYPOTHESIS_PROFILE={HYPOTHESIS_PROFILE!r}: use 'ci' (default) or 'deep'")
settings.load_profile(HYPOTHESIS_PROFILE)


def PROPERTY_EXAMPLES(n_ci: int) -> int:
    """Examples for a property test: ``n_ci`` in the default profile, the deep profile's count under
    HYPOTHESIS_PROFILE=deep."""
    return n_ci if HYPOTHESIS_PROFILE == "ci" else settings.get_profile("deep").max_examples

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"

# The OCP compiles its NLP by default (a few s, once per structure, cached on disk); the suite builds
# dozens of structures, so it uses CasADi's virtual machine unless a test asks for compiled="yes", and
# compiles into a folder of its own, not the user's cache (both overridable from the environment).
os.environ.setdefault("STANDUP_OCP_COMPILED", "no")
os.environ.setdefault("STANDUP_CACHE_DIR", str(Path(tempfile.gettempdir()) / f"standup-test-cache-{os.getuid()}"))


@pytest.fixture(scope="session")
def default_cohort():
    """The built-in synthetic cohort with its default arguments (``humans.build_cohort()``: 6.5 s),
    built once per session for the tests that only read it (its target, its subjects)."""
    from humans import build_cohort
    return build_cohort()


@pytest.fixture(scope="session")
def default_problem(default_cohort):
    """The default stand-up problem: the built-in cohort's target, HOAP-3 Table I, real postures."""
    from ocp.problem import hoap3_problem
    tg = default_cohort.target
    return hoap3_problem(tg.s, tg.mean)


def synthetic_target(s):
    """A smooth target reward profile at ``s`` (not the cohort's: quick to make, known by formula)."""
    import numpy as np
    return 0.45 + 0.15 * np.sin(np.pi * s) ** 2


def synthetic_problem():
    """The default robot's problem for :func:`synthetic_target` on 41 points."""
    import numpy as np
    from ocp.problem import hoap3_problem
    s = np.linspace(0, 1, 41)
    return hoap3_problem(s, synthetic_target(s))


@functools.lru_cache(maxsize=None)
def derived(**kw):
    from derive import ModelSpec, casadi_functions, derive
    spec = ModelSpec(**kw)
    sym = derive(spec)
    return spec, sym, casadi_functions(sym)


def random_params(spec, rng):
    n = spec.n_links
    vals = {"g": 9.80665, "h": rng.uniform(0.0, 0.08), "m": rng.uniform(0.3, 5.0, n),
            "l": rng.uniform(0.05, 0.5, n)}
    if spec.com_offset:         # signed 2-D offsets: along (some below the joint) and perpendicular
        vals["c"] = rng.uniform(-0.2, 1.1, n) * vals["l"]
        vals["d"] = rng.uniform(-0.3, 0.3, n) * vals["l"]
    if spec.inertia:
        vals["I"] = rng.uniform(0.0, 0.05, n)
    from derive import pack_params
    return pack_params(spec, vals)


def random_states(n, k, rng):
    return (rng.uniform(-1.6, 1.6, (k, n)), rng.uniform(-4, 4, (k, n)), rng.uniform(-30, 30, (k, n)))


def rel_err(a, b):
    """Largest |a - b| relative to the largest |b| of the same vector (per row)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    scale = np.maximum(np.max(np.abs(b), axis=-1, keepdims=True), 1e-300)
    return float(np.max(np.abs(a - b) / scale))


@pytest.fixture
def rng():
    return np.random.default_rng(20131015)


def need_shared():
    if not SHARED.is_dir():
        if os.environ.get("CI"):
            pytest.fail(f"{SHARED} is missing but CI is set: the shared data must be present in CI")
        pytest.skip(f"needs the shared data folder {SHARED} (absent in a user's fresh clone)")
    return SHARED


def need_module(name: str, why: str = ""):
    """``import name``, or skip with a message; in CI (``CI`` set) a missing or broken optional
    component the tests need fails instead of skipping silently (as :func:`need_shared` does)."""
    import importlib
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        if os.environ.get("CI"):
            pytest.fail(f"the module {name} is missing or broken but CI is set: {exc}")
        pytest.skip(f"needs the optional module {name}" + (f" ({why})" if why else "") + f": {exc}",
                    allow_module_level=True)


def assert_png(path, size=None, min_ink: float = 0.02, min_colours: int = 3):
    """A figure that is really there: the file decodes as an image (matplotlib.image.imread), has the
    expected ``size`` (width, height) in pixels if given, and is not blank (at least ``min_ink`` of the
    pixels differ from the background colour, at least ``min_colours`` colours)."""
    import matplotlib.image as mpimg
    img = mpimg.imread(str(path))
    assert img.ndim == 3 and img.shape[2] in (3, 4), (path, img.shape)
    if size is not None:
        assert (img.shape[1], img.shape[0]) == tuple(size), (path, img.shape)
    rgb = img[..., :3]
    ink = np.any(np.abs(rgb - rgb[0, 0]) > 0.05, axis=-1).mean()
    assert ink >= min_ink, f"{path}: only {ink:.1%} of the pixels differ from the background"
    colours = np.unique((rgb.reshape(-1, 3) * 255).astype(np.uint8), axis=0).shape[0]
    assert colours >= min_colours, f"{path}: {colours} colour(s)"
    return img


#: a 4-link chain (shank, thigh, pelvis, torso; joints ankle, knee, hip, lumbar) with COM offsets, for
#: the tests of code written for any model when generated/ does not ship one
CHAIN4_TOML = """[[model]]
name = "chain4"
description = "test model: 4 links, COM offsets"
n_links = 4
link_names = ["shank", "thigh", "pelvis", "torso"]
joint_names = ["ankle", "knee", "hip", "lumbar"]
com_offset = true
"""


@pytest.fixture(scope="session")
def chain4_model(tmp_path_factory):
    """A 4-link :class:`derive.Model` with generated C: generated/chain4 when it is shipped, else the
    chain of :data:`CHAIN4_TOML` generated (``python -m derive``) into a temporary folder."""
    import subprocess
    import sys
    from derive import Model, ModelError
    try:
        return Model.load("chain4")
    except ModelError:
        pass
    d = tmp_path_factory.mktemp("chain4")
    (d / "chain4.toml").write_text(CHAIN4_TOML)
    subprocess.run([sys.executable, "-m", "derive", "--models", str(d / "chain4.toml"), "--out", str(d / "gen"), "-q"],
                   check=True, capture_output=True, cwd=Path(__file__).resolve().parents[1])
    return Model.load("chain4", root=d / "gen")


def hoap3_with_lumbar(tmp_path) -> Path:
    """A robot.toml that also maps a model joint ``lumbar`` to HOAP-3's waist servo (column 20, one
    servo, +209 counts per DH degree, +-30 deg, 1 / 2 N m: made-up numbers, not HOAP-3's): a test robot
    for 4-link models."""
    import re
    from hoap3.robot import ROBOT_TOML
    text = ROBOT_TOML.read_text()
    if not re.search(r'^lumbar = "waist_pitch"', text, re.M):
        text = text.replace('hip = "hip_pitch"\n', 'hip = "hip_pitch"\nlumbar = "waist_pitch"\n', 1)
    # drop whatever robot.toml says about the waist pitch by now, then add the test's numbers
    text = re.sub(r"^waist_pitch_(deg|avg_Nm|peak_Nm) = .*\n", "", text, flags=re.M)
    text = re.sub(r"^\[servos\.waist_pitch\]\n(?:[^\[\n].*\n|\n)*", "", text, flags=re.M)
    text = text.replace("margin_deg = 1.0\n", "margin_deg = 1.0\nwaist_pitch_deg = [-30.0, 30.0]\n", 1)
    text = text.replace("legs = 2\n", "legs = 2\nwaist_pitch_avg_Nm = 1.0\nwaist_pitch_peak_Nm = 2.0\n", 1)
    text += "\n[servos.waist_pitch]\ncolumns = [20]\ncounts_per_deg = 209.0\noffset_counts = 0\nmirrored = false\n"
    path = tmp_path / "robot_lumbar.toml"
    path.write_text(text)
    return path
