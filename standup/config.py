"""The main job's configuration: ``default.toml`` merged with a user's TOML, checked key by key."""
from __future__ import annotations

import copy
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

__all__ = ["ConfigError", "load_config", "DEFAULT_TOML", "dumps_toml"]

DEFAULT_TOML = Path(__file__).resolve().parent / "default.toml"

_CHOICES = {
    ("robot", "model"): ("fatip3",),
    ("robot", "torque_limits"): ("peak", "average"),
    ("robot", "parameters"): ("identified", "table1"),
    ("cohort", "w_zmp"): ("cubic", "one"),
    ("ocp", "transcription"): ("trapezoidal", "hermite_simpson"),
    ("ocp", "kl_variant"): ("literal", "normalised", "generalised"),
    ("identification", "angles"): ("commanded", "encoders"),
    ("identification", "combine"): ("force_weighted", "mean"),
    ("identification", "zmp"): ("eq1", "paper"),
}


class ConfigError(ValueError):
    """A configuration key that is unknown, of the wrong type or out of range."""


#: numeric keys with a lower bound
_MINIMUM = {("ocp", "starts"): 1, ("ocp", "n_intervals"): 2, ("ocp", "start_amplitude_deg"): 0.0,
            ("mujoco", "delay_cycles"): 1, ("sil", "delay_cycles"): 1, ("deploy", "zmp_margin_m"): 0.0,
            ("problem", "zmp_margin_m"): 0.0}


def _type_ok(default, value) -> bool:
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, list):
        return isinstance(value, list) and len(value) == len(default) and all(_type_ok(d, v) for d, v in zip(default, value))
    return isinstance(value, type(default))


def load_config(path: str | Path | None = None) -> dict:
    cfg = tomllib.loads(DEFAULT_TOML.read_text())
    if path is None:
        return cfg
    path = Path(path)
    try:
        user = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such configuration file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    out = copy.deepcopy(cfg)
    for section, table in user.items():
        if section not in cfg:
            raise ConfigError(f"{path}: unknown section [{section}]; known: {', '.join(cfg)}")
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: {section} must be a table [{section}]")
        for key, value in table.items():
            if key not in cfg[section]:
                raise ConfigError(f"{path}: unknown key [{section}] {key}; known: {', '.join(cfg[section])}")
            default = cfg[section][key]
            if not _type_ok(default, value):
                raise ConfigError(f"{path}: [{section}] {key} = {value!r}: expected {type(default).__name__}"
                                  + (f" of length {len(default)}" if isinstance(default, list) else ""))
            choices = _CHOICES.get((section, key))
            if choices and value not in choices:
                raise ConfigError(f"{path}: [{section}] {key} = {value!r}: choose one of {', '.join(choices)}")
            lo = _MINIMUM.get((section, key))
            if lo is not None and value < lo:
                raise ConfigError(f"{path}: [{section}] {key} = {value!r}: must be >= {lo}")
            out[section][key] = value
    return out


def dumps_toml(cfg: dict) -> str:
    """The resolved configuration as TOML (for the run folder)."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)
    lines = []
    for section, table in cfg.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {val(v)}" for k, v in table.items()]
        lines.append("")
    return "\n".join(lines)
