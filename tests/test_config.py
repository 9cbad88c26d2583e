"""The configuration: one schema, every key's bad values refused naming ``[table] key`` and the range,
file-level errors named, a TOML writer that round-trips anything, and a Hypothesis property."""
import math
import re
import tomllib

import pytest

import generated
import tomli_w
from hypothesis import given, settings, strategies as st

from conftest import PROPERTY_EXAMPLES
from standup.config import DEFAULT_TOML, SCHEMA, ConfigError, check_paths, dumps_toml, load_config, validate

DEFAULTS = tomllib.loads(DEFAULT_TOML.read_text())


def write(tmp_path, section, key, value, name="c.toml"):
    path = tmp_path / name
    path.write_text(tomli_w.dumps({section: {key: value}}))
    return path


def _bad_values(section, key):
    """(label, value) pairs every one of which the schema must refuse for this key."""
    f = SCHEMA[(section, key)]
    default = DEFAULTS[section][key]
    out = []
    if f.kind in ("int", "float"):
        n = f.length or (len(default) if f.per_joint else 0)
        wrap = (lambda v: [v] * n) if n else (lambda v: v)
        out += [("nan", wrap(math.nan)), ("inf", wrap(math.inf)), ("-inf", wrap(-math.inf)), ("string", wrap("1")),
                ("bool", wrap(True))]
        if f.kind == "int":
            out.append(("float for int", wrap(1.5)))
        if f.lo is not None:
            step = 1 if f.kind == "int" else max(abs(f.lo) * 1e-6, 1e-9)
            out.append(("below lo", wrap(f.lo if f.lo_open else f.lo - step)))
            out.append(("far below lo", wrap(f.lo - 1e6)))
        if f.hi is not None:
            step = 1 if f.kind == "int" else max(abs(f.hi) * 1e-6, 1e-9)
            out.append(("above hi", wrap(f.hi if f.hi_open else f.hi + step)))
        if n:
            out.append(("short list", default[:-1]))
            out.append(("scalar for list", default[0]))
            out.append(("one element nan", default[:-1] + [math.nan]))
        if f.increasing:
            out.append(("reversed", default[::-1]))
            out.append(("equal", [default[0]] * f.length))
    elif f.kind == "bool":
        out += [("int for bool", 1), ("string for bool", "true")]
    else:
        out += [("int for str", 5), ("list for str", [default])]
        if f.kind == "choice":
            out.append(("not a choice", default + "x"))
    return out


CASES = [(s, k, label, v) for (s, k) in SCHEMA for label, v in _bad_values(s, k)]


@pytest.mark.parametrize("section,key,label,value", CASES, ids=[f"{s}.{k}-{lab}" for s, k, lab, _ in CASES])
def test_every_bad_value_of_every_key_is_refused_by_name(tmp_path, section, key, label, value):
    path = write(tmp_path, section, key, value)
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    msg = str(exc.value)
    assert f"{path}: [{section}] {key} = " in msg, msg
    f = SCHEMA[(section, key)]
    if label in ("below lo", "far below lo", "above hi", "nan", "inf", "-inf") and f.kind in ("int", "float"):
        assert f.range_text() in msg, msg           # the allowed range is named


@pytest.mark.parametrize("section,key", [k for k, f in SCHEMA.items() if f.kind in ("int", "float")])
def test_the_bounds_themselves_are_accepted_when_closed(tmp_path, section, key):
    f = SCHEMA[(section, key)]
    for bound, is_open in ((f.lo, f.lo_open), (f.hi, f.hi_open)):
        if bound is None or is_open:
            continue
        v = int(bound) if f.kind == "int" else float(bound)
        n = f.length or (len(DEFAULTS[section][key]) if f.per_joint else 0)
        value = [v] * n if n else v
        if f.increasing:
            value = [v, v + 1.0] if bound == f.lo else [v - 1.0, v]
        cfg = load_config(write(tmp_path, section, key, value))
        assert cfg[section][key] == value


def test_the_issue_values_are_refused_before_any_stage_with_key_and_range(tmp_path):
    """The values of issue 12 that used to fail deep in the pipeline."""
    cases = {("problem", "duration_s"): (math.inf, "in (0, 60]"),
             ("ocp", "duration_bounds_s"): ([6.0, 1.0], "must be increasing"),
             ("ocp", "max_iter"): (-5, ">= 1"), ("ocp", "tol"): (-1.0, "in (0, 1]"),
             ("ocp", "regularisation"): (-1.0, ">= 0"), ("ocp", "start_amplitude_deg"): (math.inf, "in [0, 90]"),
             ("cohort", "trials"): (0, "in [1, 1000]"), ("sil", "servo_kp_Nm_per_rad"): ([math.nan] * 3, "> 0"),
             ("baseline", "seed"): (-1, ">= 0"), ("identification", "bootstrap"): (-1, "in [2, 10000]"),
             ("baseline", "popsize"): (0, "in [2, 1000]"), ("baseline", "maxiter"): (-1, ">= 1"),
             ("export", "max_step_deg"): (math.nan, "in (0, 180]"),
             ("export", "line_period_ms"): (0, "in [1, 1000]")}
    for (section, key), (value, text) in cases.items():
        with pytest.raises(ConfigError, match=rf"\[{section}\] {key} = .*{re.escape(text)}"):
            load_config(write(tmp_path, section, key, value))


def test_schema_and_defaults_describe_the_same_keys():
    assert {(s, k) for s in DEFAULTS for k in DEFAULTS[s]} == set(SCHEMA)
    assert validate(load_config()) == DEFAULTS


def test_stage_wise_solvers_only_with_their_structure():
    """[ocp] solver fatrop / riccati: refused with the chair model or free time (riccati: Hermite-Simpson
    is fine, fatrop: not), each clash named; "auto" and "ipopt" take everything."""
    cfg = load_config()
    cfg["ocp"]["solver"] = "riccati"
    with pytest.raises(ConfigError, match=r"\[ocp\] solver = 'riccati' takes the default structure only, but "
                                          r".*\[deploy\] chair_model = true.*use solver = \"auto\""):
        validate(cfg, "x.toml")
    cfg["deploy"]["chair_model"] = False
    cfg["ocp"]["transcription"] = "hermite_simpson"
    assert validate(cfg, "x.toml") is cfg
    cfg["ocp"]["solver"], cfg["ocp"]["free_time"] = "fatrop", True
    with pytest.raises(ConfigError, match=r"free_time = true; x.toml: \[ocp\] transcription = 'hermite_simpson' "
                                          r"\(fatrop: trapezoidal only\)"):
        validate(cfg, "x.toml")
    for solver in ("auto", "ipopt"):
        cfg = load_config()
        cfg["ocp"]["solver"] = solver
        assert validate(cfg, "x.toml") is cfg


def test_unknown_missing_and_malformed_tables(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[ocp]\nn_interval = 5\n")
    with pytest.raises(ConfigError, match=r"unknown key \[ocp\] n_interval; known: n_intervals"):
        load_config(p)
    p.write_text("[solver]\ntol = 1e-3\n")
    with pytest.raises(ConfigError, match=r"unknown section \[solver\]"):
        load_config(p)
    p.write_text("ocp = 5\n")
    with pytest.raises(ConfigError, match=r"ocp must be a table \[ocp\]"):
        load_config(p)
    cfg = load_config()
    del cfg["export"]
    with pytest.raises(ConfigError, match=r"missing table \[export\]"):
        validate(cfg, "x.toml")
    cfg = load_config()
    del cfg["ocp"]["tol"]
    with pytest.raises(ConfigError, match=r"x.toml: missing key \[ocp\] tol"):
        validate(cfg, "x.toml")
    (tmp_path / "empty.toml").write_text("")
    assert load_config(tmp_path / "empty.toml") == DEFAULTS       # a missing table in a user file: its defaults


def test_file_level_errors_name_the_file_and_line(tmp_path, monkeypatch):
    with pytest.raises(ConfigError, match="is a folder, not a configuration file"):
        load_config(tmp_path)
    with pytest.raises(ConfigError, match="no such configuration file"):
        load_config(tmp_path / "nope.toml")
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    with pytest.raises(ConfigError, match=rf"{binary}: not a UTF-8 text file \(binary: a NUL byte at line 3, byte offset 8\)"):
        load_config(binary)
    bad = tmp_path / "s.toml"
    bad.write_text("[ocp]\ntol = 1e-3\nmax_iter = = 5\n")
    with pytest.raises(ConfigError, match=rf"^{bad}:3: not valid TOML: .*\(column \d+\)$"):
        load_config(bad)
    bom = tmp_path / "bom.toml"
    bom.write_bytes("\ufeff[ocp]\nmax_iter = 7\n".encode("utf-8"))
    assert load_config(bom)["ocp"]["max_iter"] == 7
    unreadable = tmp_path / "u.toml"
    unreadable.write_text("[ocp]\n")
    from pathlib import Path
    real = Path.read_bytes

    def deny(self):
        if self == unreadable:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)
    monkeypatch.setattr(Path, "read_bytes", deny)
    with pytest.raises(ConfigError, match=rf"{unreadable}: cannot be read \(Permission denied\)"):
        load_config(unreadable)


def test_cohort_folder_must_be_a_folder_when_a_run_starts(tmp_path):
    cfg = load_config()
    check_paths(cfg)                     # empty: the synthetic cohort
    cfg["cohort"]["folder"] = str(tmp_path / "missing")
    with pytest.raises(ConfigError, match=r"\[cohort\] folder = .*missing': no such folder"):
        check_paths(cfg)
    (tmp_path / "f").write_text("x")
    cfg["cohort"]["folder"] = str(tmp_path / "f")
    with pytest.raises(ConfigError, match=r"\[cohort\] folder = .*: not a folder"):
        check_paths(cfg)


def test_run_folder_config_round_trips_awkward_strings(tmp_path):
    """The old hand-written writer escaped neither backslash nor newline."""
    cfg = load_config()
    awkward = 'C:\\Users\\ana\\trials\n"quoted" \'single\' é 漢字 \t tab \\n literal'
    cfg["cohort"]["folder"] = awkward
    path = tmp_path / "config.toml"
    path.write_text(dumps_toml(cfg), encoding="utf-8")
    back = load_config(path)
    assert back["cohort"]["folder"] == awkward
    assert back == cfg


# Hypothesis --------------------------------------------------------------------------------------------
#: keys whose valid values depend on what is generated and on the robot's data, not on the schema alone
_THREE_LINKS = [m for m in generated.models() if generated.manifest(m)["spec"]["n_links"] == 3]   # the defaults' lists
_LIFTED = [m for m in generated.models() if generated.manifest(m)["spec"].get("com_offset")
           or generated.manifest(m)["spec"].get("inertia")]      # their OCPs are lifted: not fatrop's nor riccati's
_MODEL_VALUES = {("model", "name"): st.sampled_from(_THREE_LINKS), ("model", "root"): st.just(""),
                 ("robot", "parameters"): st.just("identified")}   # every model has it


def _value(f, default, n_joints=3):
    if f.kind == "bool":
        return st.booleans()
    if f.kind == "choice":
        return st.sampled_from(f.choices)
    if f.kind in ("str", "folder"):
        return st.text(max_size=30)
    if f.kind == "folders":
        return st.lists(st.text(min_size=1, max_size=30), max_size=3)
    lo = f.lo if f.lo is not None else -1e6
    hi = f.hi if f.hi is not None else 1e6
    if f.kind == "int":
        one = st.integers(int(math.ceil(lo)) + (1 if f.lo_open and lo == int(lo) else 0),
                          int(math.floor(hi)) - (1 if f.hi_open and hi == int(hi) else 0))
    else:
        one = st.floats(lo, hi, exclude_min=f.lo_open, exclude_max=f.hi_open, allow_nan=False)
    n = f.length or (n_joints if f.per_joint else 0)
    if not n:
        return one
    lists = st.lists(one, min_size=n, max_size=n)
    return lists.filter(lambda v: all(a < b for a, b in zip(v, v[1:]))) if f.increasing else lists


def _solver_fits(cfg: dict) -> dict:
    """A stage-wise solver only where its structure holds (config.check_solver's cross-key rules): else
    "auto", which takes every structure; a coarse grid only for riccati or auto, coarser than the grid."""
    if cfg["ocp"]["solver"] in ("fatrop", "riccati") and (
            cfg["deploy"]["chair_model"] or cfg["ocp"]["free_time"]
            or (cfg["ocp"]["solver"] == "fatrop" and cfg["ocp"]["transcription"] != "trapezoidal")
            or cfg["ocp"]["kl_variant"] != "generalised" or cfg["ocp"]["similarity_weight"] > 0
            or cfg["model"]["name"] in _LIFTED):        # a model with COM offsets or inertias: a lifted OCP
        cfg["ocp"]["solver"] = "auto"
    c = cfg["ocp"]["coarse_intervals"]          # mesh sequencing: riccati's (or auto's), on a coarser grid
    if c and (cfg["ocp"]["solver"] not in ("riccati", "auto") or not 2 <= c < cfg["ocp"]["n_intervals"]
              or cfg["ocp"]["transcription"] != "trapezoidal"):
        cfg["ocp"]["coarse_intervals"] = 0
    return cfg


CONFIGS = st.fixed_dictionaries({s: st.fixed_dictionaries({k: (_MODEL_VALUES[(s, k)] if (s, k) in _MODEL_VALUES else _value(SCHEMA[(s, k)], DEFAULTS[s][k]))
                                                           for k in DEFAULTS[s]}) for s in DEFAULTS}).map(_solver_fits)
PROFILE = settings(max_examples=PROPERTY_EXAMPLES(60))     # HYPOTHESIS_PROFILE=deep for more


@PROFILE
@given(cfg=CONFIGS)
def test_property_any_valid_config_round_trips(tmp_path, cfg):
    path = tmp_path / "rt.toml"
    path.write_text(dumps_toml(cfg), encoding="utf-8")
    assert load_config(path) == cfg


@PROFILE
@given(cfg=CONFIGS, data=st.data())
def test_property_a_mutated_config_is_a_named_error_or_a_valid_config(tmp_path, cfg, data):
    text = dumps_toml(cfg).encode("utf-8")
    edits = data.draw(st.lists(st.tuples(st.integers(0, max(len(text) - 1, 0)), st.integers(0, 255),
                                         st.sampled_from(["set", "insert", "delete"])), min_size=1, max_size=4))
    b = bytearray(text)
    for pos, byte, how in edits:
        pos = min(pos, len(b) - 1)
        if how == "set" and b:
            b[pos] = byte
        elif how == "insert":
            b.insert(pos, byte)
        elif b:
            del b[pos]
    path = tmp_path / "mut.toml"
    path.write_bytes(bytes(b))
    try:
        out = load_config(path)
    except ConfigError as exc:
        assert str(exc).startswith(str(path)), exc
    else:
        assert validate(out) is out


def test_the_model_keys_are_checked_against_the_generated_models_and_the_joints(tmp_path):
    """[model] name must be a generated model (the message lists them); every per-joint list must have
    one value per joint of that model (fatip3: 3, named); [robot] parameters a set the robot has."""
    path = tmp_path / "c.toml"
    path.write_text('[model]\nname = "nosuch"\n')
    with pytest.raises(ConfigError, match=r"\[model\] name = 'nosuch': .*no generated model 'nosuch'.*generated models: .*fatip3"):
        load_config(path)
    path.write_text('[problem]\nq_start_deg = [10.0, -50.0, 10.0, 0.0]\n')
    with pytest.raises(ConfigError, match=r"\[problem\] q_start_deg = .*4 values; model fatip3 has 3 joints "
                                          r"\(ankle, knee, hip\)"):
        load_config(path)
    path.write_text('[robot]\nparameters = "estimate"\n')
    with pytest.raises(ConfigError, match=r"\[robot\] parameters = 'estimate': model fatip3 has the parameter sets "
                                          r"table1, identified"):
        load_config(path)
    path.write_text('[model]\nroot = "/no/such/folder"\n')
    with pytest.raises(ConfigError, match=r"\[model\] root = '/no/such/folder': no such folder"):
        load_config(path)


def test_a_model_the_robot_has_no_joint_data_for_is_refused_before_any_stage(tmp_path):
    """chain4's lumbar joint is HOAP-3's waist pitch, for which robot.toml holds no range or torque limit:
    refused by the configuration check (exit 2 before the first stage), naming the missing key."""
    path = tmp_path / "c4.toml"
    path.write_text('[model]\nname = "chain4"\n[problem]\nq_start_deg = [27.5, -53.3, 11.5, 0.0]\n'
                    'q_end_deg = [27.7, -17.6, -0.7, 0.0]\n[baseline]\nkp_Nm_per_rad = [60.0, 60.0, 40.0, 40.0]\n'
                    'kd_Nms_per_rad = [2.0, 2.0, 1.5, 1.5]\n[sil]\nservo_kp_Nm_per_rad = [2000.0, 2000.0, 1200.0, 1200.0]\n'
                    'servo_kd_Nms_per_rad = [25.0, 25.0, 15.0, 15.0]\n')
    with pytest.raises(ConfigError, match=r"\[model\] name = 'chain4': HOAP-3 lacks data for this model's joints: .*"
                                          r"waist_pitch_deg .*'lumbar'"):
        load_config(path)


@pytest.mark.parametrize("body, text", [
    ("[ocp]\ncoarse_intervals = 25\n", "mesh sequencing is riccati's, on the trapezoidal rule (got solver 'ipopt'"),
    ("[ocp]\nsolver = 'auto'\ncoarse_intervals = 100\n", "need 0 (off) or an integer in [2, n_intervals = 100)"),
    ("[ocp]\nsolver = 'auto'\nn_intervals = 20\ncoarse_intervals = 1\n", "in [2, n_intervals = 20)"),
    ("[ocp]\nsolver = 'auto'\ntranscription = 'hermite_simpson'\ncoarse_intervals = 25\n",
     "transcription 'hermite_simpson'")])
def test_coarse_intervals_is_refused_with_its_key_where_it_cannot_sequence(tmp_path, body, text):
    """[ocp] coarse_intervals (mesh sequencing): refused at load, the file and key named, where the solver,
    the transcription or the grid cannot take it; accepted with auto (riccati where it applies)."""
    f = tmp_path / "c.toml"
    f.write_text(body)
    with pytest.raises(ConfigError, match=re.escape(f"{f}: [ocp] coarse_intervals = ")) as exc:
        load_config(f)
    assert text in str(exc.value), str(exc.value)
    f.write_text("[ocp]\nsolver = 'auto'\ncoarse_intervals = 25\n")
    assert load_config(f)["ocp"]["coarse_intervals"] == 25
