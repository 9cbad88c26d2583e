"""The names of the generated code: what a model may be called, what two models may not share, and
what python -m derive writes where (probe12 findings 1, 2, 3, 4, 10, 11, 15, 16 and the noticed
`--check --out`)."""
from __future__ import annotations

import copy
import dataclasses
import pickle
import re
import shutil
import subprocess
import warnings

import pytest

import generated
from derive import ModelSpec, SpecError, load_specs
from derive.codegen import c_names, check_distinct, render_model, write_generated
from conftest import ROOT

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]


def _toml(tmp_path, body, name="my_models.toml"):
    path = tmp_path / name
    path.write_text(body)
    return path


# --- c_names is what the rendered C defines ---------------------------------------------------------
@pytest.mark.parametrize("spec,forms", [
    (ModelSpec(name="k3", n_links=3), None),
    (ModelSpec(name="k4", n_links=4, com_offset=True, inertia=True, link_names=("a", "b", "c", "d"),
               fixed={"g": 9.81}), None),
    (ModelSpec(name="k2", n_links=2), {"fd": "ldl"}),
], ids=["plain", "offsets-inertia-fixed", "fd-ldl"])
def test_c_names_lists_every_macro_and_external_function_the_c_defines(spec, forms):
    """Read off the rendered files (not from c_names' own lists): every #define of a header and every
    non-static function definition at the start of a line is among c_names, keyed in upper case (a
    .c file's own macros stay in its translation unit)."""
    files = render_model(spec, forms=forms)
    names = c_names(spec)
    found = set()
    for rel, text in files.items():
        if not rel.endswith((".c", ".h")) or rel.endswith("standup_model.h"):
            continue
        if rel.endswith(".h"):
            found |= set(re.findall(r"^#define (\w+)", text, re.M))
        found |= set(re.findall(r"^(?!static)[a-z]\w*[ *]+(\w+)\([^;]*\{\s*$", text, re.M))
    assert found, "nothing parsed"
    missing = sorted(n for n in found if n.upper() not in names)
    assert not missing, missing
    # the file names a -I search finds
    assert {f"{spec.name}.h", f"{spec.name}_casadi.h"} <= {rel.split("/")[1] for rel in files}
    assert f"{spec.name.upper()}_CASADI.H" in names and f"{spec.name.upper()}/" in names


# --- names two models may not share, names no model may take -----------------------------------------
@pytest.mark.parametrize("pair", [("leg", "LEG"), ("q", "q_id"), ("a", "a_cs_id"), ("leg", "leg_P")],
                         ids=["case", "q_id_zmp", "a_cs_id_zmp", "guard-vs-param-macro"])
def test_colliding_pairs_are_refused_naming_both_and_a_shared_name(tmp_path, pair):
    body = "".join(f'[[model]]\nname = "{n}"\nn_links = 2\n' for n in pair)
    path = _toml(tmp_path, body)
    with pytest.raises(SpecError) as err:
        load_specs(path)
    msg = str(err.value)
    assert str(path) in msg and all(repr(n) in msg for n in pair), msg
    specs = [ModelSpec(name=n, n_links=2) for n in pair]     # the Python API refuses them too
    with pytest.raises(SpecError):
        write_generated(specs, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_name_extending_another_without_a_clash_is_accepted_and_links(tmp_path):
    """leg and leg_v2 share no name (leg's are leg_<suffix>, none is v2_...): both in one binary; a
    model named after another's function (a_check_params) is a folder and a CMake target, no symbol."""
    assert [s.name for s in load_specs(_toml(tmp_path, '[[model]]\nname = "a"\nn_links = 2\n[[model]]\n'
                                                       'name = "a_check_params"\nn_links = 2\n', "x.toml"))] \
        == ["a", "a_check_params"]
    path = _toml(tmp_path, '[[model]]\nname = "leg"\nn_links = 2\n[[model]]\nname = "leg_v2"\nn_links = 3\n')
    specs = load_specs(path)
    out = tmp_path / "gen"
    write_generated(specs, out)
    main = tmp_path / "main.c"
    main.write_text('#include "leg.h"\n#include "leg_v2.h"\nint main(void) { double p[8] = {0};\n'
                    "  return leg_check_params(p) + leg_v2_check_params(p) == 0 ? 0 : 1; }\n")
    srcs = [str(s) for n in ("leg", "leg_v2") for s in generated.sources(n, out)]
    r = subprocess.run(["gcc", *STRICT, f"-I{out / 'leg'}", f"-I{out / 'leg_v2'}", str(main), *srcs, "-lm",
                        "-o", str(tmp_path / "a.out")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert subprocess.run([str(tmp_path / "a.out")]).returncode == 0     # p = 0: index 0 (g) invalid, both


@pytest.mark.parametrize("name,why", [
    ("all", "CMake"), ("ALL", "CMake"), ("Install", "CMake"), ("zero_check", "CMake"),
    ("math", "standard header"), ("stdint", "standard header"), ("sm", "'sm'"), ("SM_id", "'sm'"),
    ("sc", "'sc'"), ("sc_step", "'sc'"), ("standup_model", "'standup'"), ("standup_controller", "'standup'"),
    ("firmware", "controller"), ("test_controller", "controller"),
    ("_leg", "'_'"), ("leg_", "'_'"), ("my__leg", "'__'"),
])
def test_reserved_model_names_are_refused_saying_why(name, why):
    with pytest.raises(SpecError) as err:
        ModelSpec(name=name, n_links=2)
    assert repr(name) in str(err.value) and why in str(err.value), str(err.value)


@pytest.mark.parametrize("name", ["m", "alpha", "mleg", "small", "scissor", "standing", "maths", "leg_2", "Leg"])
def test_names_near_the_reserved_ones_are_accepted(name):
    assert ModelSpec(name=name, n_links=2).name == name


def test_link_names_equal_ignoring_case_are_refused_naming_them():
    with pytest.raises(SpecError, match=r"Shank.*shank|shank.*Shank"):
        ModelSpec(name="x", n_links=3, link_names=("shank", "Shank", "trunk"))
    assert ModelSpec(name="x", n_links=2, link_names=("shank", "shank2")).link_names == ("shank", "shank2")


@pytest.mark.parametrize("body,key", [('[[model]]\nn_links = 2\n', "name"), ('[[model]]\nname = "leg"\n', "n_links"),
                                      ("[[model]]\ncom_offset = true\n", "name, n_links")])
def test_a_model_table_without_name_or_n_links_names_the_missing_key(tmp_path, body, key):
    path = _toml(tmp_path, body)
    with pytest.raises(SpecError) as err:
        load_specs(path)
    assert str(path) in str(err.value) and f"missing key(s) {key}" in str(err.value), str(err.value)


# --- ModelSpec is hashable, and stays so --------------------------------------------------------------
def test_model_spec_hash_equality_copy_and_pickle():
    a = ModelSpec(name="x", n_links=2, fixed={"g": 9.81, "h": 0.0})
    b = ModelSpec(name="x", n_links=2, fixed={"h": 0.0, "g": 9.81})
    c = ModelSpec(name="x", n_links=2, fixed={"g": 9.8})
    assert a == b and hash(a) == hash(b) and len({a, b, c}) == 2 and {a: 1}[b] == 1
    for clone in (copy.copy(a), copy.deepcopy(a), pickle.loads(pickle.dumps(a)), dataclasses.replace(a)):
        assert clone == a and hash(clone) == hash(a)
    with pytest.raises(TypeError):
        a.fixed["g"] = 1.0                       # would change a frozen spec's hash
    assert a.fixed == {"g": 9.81, "h": 0.0} and a.as_dict()["fixed"] == {"g": 9.81, "h": 0.0}


# --- the generated C refuses -ffast-math --------------------------------------------------------------
@pytest.mark.parametrize("flag", ["-ffast-math", "-ffinite-math-only"])
@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_generated_c_refuses_fast_math_at_compile_time(cc, flag):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} not installed")
    for src in generated.sources("fatip3"):
        r = subprocess.run([cc, *STRICT, "-O2", flag, f"-I{src.parent}", "-c", str(src), "-o", "/dev/null"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode != 0 and "without -ffast-math" in r.stderr, (src.name, r.stderr[-800:])
        r = subprocess.run([cc, *STRICT, "-O2", f"-I{src.parent}", "-c", str(src), "-o", "/dev/null"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr[-800:]


# --- python -m derive: the package keeps the shipped models; removals are said; --check names the folder --
def test_a_user_model_file_is_not_written_into_the_package(tmp_path, monkeypatch, capsys):
    import derive.__main__ as cli
    pkg = tmp_path / "generated"
    shutil.copytree(generated.ROOT, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    before = {p: p.read_bytes() for p in pkg.rglob("*") if p.is_file()}
    monkeypatch.setattr(cli, "default_out", lambda: pkg)
    user = _toml(tmp_path, '[[model]]\nname = "myleg"\nn_links = 2\n')
    for extra in ([], ["--check"], ["--out", str(pkg)]):
        assert cli.main(["--models", str(user), "-q", *extra]) == 2
        err = capsys.readouterr().err
        assert str(user) in err and "--out DIR" in err and "nothing was written" in err, err
    assert {p: p.read_bytes() for p in pkg.rglob("*") if p.is_file()} == before
    assert cli.main(["--check", "-q"]) == 0          # the default model file still checks the package


def test_writing_into_a_folder_says_which_models_it_removes(tmp_path, capsys):
    from derive.__main__ import main
    out = tmp_path / "out"
    one = _toml(tmp_path, '[[model]]\nname = "one"\nn_links = 1\n', "one.toml")
    both = _toml(tmp_path, '[[model]]\nname = "one"\nn_links = 1\n[[model]]\nname = "two"\nn_links = 1\n', "b.toml")
    assert main(["--models", str(both), "--out", str(out), "-q"]) == 0
    assert "removed" not in capsys.readouterr().err
    assert main(["--models", str(one), "--out", str(out), "-q"]) == 0         # said even with -q
    err = capsys.readouterr().err
    assert "removed model(s) two" in err and "two/two.c" in err and str(out) in err, err
    assert not (out / "two").exists() and (out / "one" / "one.c").is_file()
    write_generated(load_specs(both), out)
    with pytest.warns(UserWarning, match="removed model\\(s\\) two"):
        write_generated(load_specs(one), out)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        write_generated(load_specs(one), out)    # nothing removed: nothing said


def test_check_out_names_the_folder_it_checked(tmp_path, capsys):
    from derive.__main__ import main
    out = tmp_path / "mine"
    one = _toml(tmp_path, '[[model]]\nname = "one"\nn_links = 1\n', "one.toml")
    assert main(["--models", str(one), "--out", str(out), "-q"]) == 0
    capsys.readouterr()
    assert main(["--models", str(one), "--out", str(out), "--check"]) == 0
    assert capsys.readouterr().out.strip() == f"{out} is up to date"
    (out / "one" / "one.c").write_text("/* generated by derive (model one, hash x); hand-edited */\n")
    assert main(["--models", str(one), "--out", str(out), "--check"]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"{out} is out of date (stale: one/one.c") and f"--models {one} --out {out}" in err, err
    assert "generated/" not in err


# --- the firmware project builds for a model the controller's unit tests do not cover -------------------
def test_firmware_project_builds_for_a_six_link_model_without_the_unit_tests(tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    gen = tmp_path / "gen"
    write_generated([ModelSpec(name="six", n_links=6, inertia=True)], gen)
    build = tmp_path / "build"
    r = subprocess.run(["cmake", "-S", str(ROOT / "docs" / "tutorials" / "firmware"), "-B", str(build),
                        "-DSTANDUP_MODEL=six", f"-DSTANDUP_GENERATED_DIR={gen}"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-1500:]
    assert "controller unit tests not built: they are written for models of 3 to 5 joints, six has 6" in r.stdout
    r = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (r.stdout + r.stderr)[-1500:]
    assert (build / "firmware").is_file() and not (build / "controller" / "test_controller").exists()
