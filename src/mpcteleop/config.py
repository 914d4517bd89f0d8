"""Load parameters from TOML or YAML into the frozen dataclasses of :mod:`mpcteleop.params`.

A configuration file mirrors :class:`~mpcteleop.params.SystemParams`: one table per group
(``[teleop]``, ``[mpc]``...), each key a field. Unknown keys and wrong types are errors that
name the file and the dotted key; missing keys keep their defaults. Lists become tuples. A
key given twice is an error naming the file and the line (TOML forbids it; PyYAML would keep
the last value). Across groups, a file is refused whose careless operator pushes beyond what
the watchdog accepts from a hand (:func:`check_across_groups`).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from ._input import load_yaml, read_text
from .errors import ConfigError
from .params import MAX_HORIZON_STEPS, SystemParams, renamed_choice

__all__ = [
    "DEFAULT_PRESET",
    "PRESETS",
    "check_across_groups",
    "load_params",
    "params_from_mapping",
    "params_to_dict",
    "preset",
]

T = TypeVar("T")

PRESETS: dict[str, str] = {
    "thesis": "Tables 6.1 and 6.2 of the thesis, SI units (E6): what `reproduce` runs",
    "default": "the recommended configuration: the thesis with the departures of "
    "mpcteleop.presets.default_params, each named and justified there",
}
DEFAULT_PRESET = "default"  # what every command uses unless told otherwise (reproduce: thesis)


def preset(name: str) -> SystemParams:
    """Return a named parameter preset (:data:`PRESETS`).

    ``thesis`` is Tables 6.1 and 6.2 exactly; ``default`` is
    :func:`mpcteleop.presets.default_params`; ``default~LEVER`` is the default without one
    of its departures (:data:`mpcteleop.presets.LEVERS`), for ablations.
    """
    from .presets import variant

    if name == "thesis":
        return SystemParams()
    if name.startswith("default"):
        return variant(name)
    raise ConfigError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")


def _convert(value: Any, hint: Any, key: str) -> Any:
    """Check ``value`` against the type ``hint`` and convert lists to tuples."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: expected a table, got {type(value).__name__}")
        return _build(hint, value, key)
    if origin is typing.Literal:
        if value not in args:
            renamed = renamed_choice(key.rsplit(".", 1)[-1], value)  # an old spelling
            raise ConfigError(f"{key}: {renamed or f'must be one of {list(args)}, got {value!r}'}")
        return value
    if origin in (typing.Union, types.UnionType):
        for arg in args:
            try:
                return _convert(value, arg, key)
            except ConfigError:
                continue
        raise ConfigError(f"{key}: {value!r} does not match {hint}")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list, got {type(value).__name__} {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {len(args)} entries, got {len(value)}")
        return tuple(
            _convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if hint is type(None):
        if value is not None:
            raise ConfigError(f"{key}: expected nothing (null), got {value!r}")
        return None
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {type(value).__name__} {value!r}")
        try:
            number = float(value)
        except OverflowError:  # a YAML integer has no size limit
            raise ConfigError(f"{key}: {value} is too large for a number") from None
        if not math.isfinite(number):  # TOML and YAML both spell nan and inf
            raise ConfigError(f"{key}: must be a finite number, got {value!r}")
        return number
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {type(value).__name__} {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {type(value).__name__} {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    raise ConfigError(f"{key}: unsupported parameter type {hint}")


def _build(cls: type[T], data: Mapping[str, Any], prefix: str) -> T:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        dotted = f"{prefix}.{key}" if prefix else str(key)
        if key not in names:
            raise ConfigError(f"unknown key {dotted!r}; known: {', '.join(sorted(names))}")
        kwargs[key] = _convert(value, hints[key], dotted)
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        # The fields' messages start with the field name: prefixing the group makes the
        # dotted key of the file ("mpc.horizon_steps must be ...").
        raise ConfigError(f"{prefix}.{exc}" if prefix else f"{cls.__name__}: {exc}") from None


def params_from_mapping(data: Mapping[str, Any], base: SystemParams | None = None) -> SystemParams:
    """Build :class:`SystemParams` from nested mappings, overriding ``base`` (default thesis)."""
    merged = params_to_dict(base or SystemParams())
    for group, values in data.items():
        if group not in merged:
            raise ConfigError(f"unknown key {group!r}; known: {', '.join(sorted(merged))}")
        if not isinstance(values, Mapping):
            raise ConfigError(f"{group}: expected a table, got {type(values).__name__}")
        for key in values:
            if key not in merged[group]:
                known = ", ".join(sorted(merged[group]))
                raise ConfigError(f"unknown key '{group}.{key}'; known: {known}")
        merged[group] = {**merged[group], **values}
        if group == "mpc" and "horizon_steps" in values and "step_weights" not in values:
            merged[group]["step_weights"] = _stretched(merged[group]["step_weights"], values)
    return _build(SystemParams, merged, "")


def _stretched(weights: list[float], values: Mapping[str, Any]) -> list[float]:
    """The base's per-step cost weights w of (4.21) at a new ``horizon_steps`` given alone:
    uniform weights (both presets: w = 1 at every step, Table 6.1) keep their value at every
    step; weights that differ between steps have no one stretch, so they must be given."""
    steps = values["horizon_steps"]
    if isinstance(steps, bool) or not isinstance(steps, int):
        return weights  # the field's own check names the bad value
    if not 1 <= steps <= MAX_HORIZON_STEPS:
        return weights  # the same, before a list of that many weights is built
    if len(set(weights)) != 1:
        raise ConfigError(
            f"mpc.horizon_steps = {steps} without mpc.step_weights: the base's step weights "
            f"{weights} differ between steps; give {steps} of them"
        )
    return [weights[0]] * steps


def load_params(path: str | Path, base: SystemParams | None = None) -> SystemParams:
    """Load a TOML (``.toml``) or YAML (``.yaml``/``.yml``) parameter file.

    Raises
    ------
    ConfigError
        Naming the file and the dotted key for unknown keys, wrong types and bad values
        (every number must be finite), or the file for a syntax error.
    FormatError
        The file cannot be read, or is not UTF-8 text (naming the line and byte offset).
    """
    path = Path(path)
    if path.suffix not in (".toml", ".yaml", ".yml"):
        raise ConfigError(f"{path}: unknown parameter file type (use .toml, .yaml or .yml)")
    data = _parse(path, read_text(path))
    try:
        params = params_from_mapping(data, base)
        check_across_groups(params)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return params


def check_across_groups(params: SystemParams) -> None:
    """Refuse parameters that are valid group by group but contradict each other.

    ``operator.push`` beyond ``watchdog.hand_force_max`` (in any component): the watchdog
    rejects every sample of such a hand as a sensor fault, so a careless run would drive
    with no hand at all and measure nothing, the run's only trace of it a count in the
    manifest's ``guards``. Refused rather than warned: no run is worth having from it, and
    the guard itself is exercised on purpose by ``[faults]``.

    Raises
    ------
    ConfigError
        Naming ``operator.push``, its value and ``watchdog.hand_force_max``.
    """
    push, limit = params.operator.push, params.watchdog.hand_force_max
    if any(not abs(p) <= m for p, m in zip(push, limit, strict=True)):
        raise ConfigError(
            f"operator.push = {list(push)} is beyond watchdog.hand_force_max = {list(limit)} "
            "[N, N, N m]: the watchdog would reject every sample of that hand as a sensor fault"
        )


def _parse(path: Path, text: str) -> Mapping[str, Any]:
    """The table of a TOML or YAML parameter file; an empty YAML file is an empty table."""
    try:
        data: Any = tomllib.loads(text) if path.suffix == ".toml" else load_yaml(text)
    except yaml.MarkedYAMLError as exc:  # a syntax error, a key given twice
        mark = exc.problem_mark
        where = f"{path}:{mark.line + 1}" if mark is not None else f"{path}"
        raise ConfigError(f"{where}: {exc.problem or exc}") from None
    except (ValueError, yaml.YAMLError) as exc:  # ValueError: a TOML error, or a YAML date
        raise ConfigError(f"{path}: {exc}") from None
    except RecursionError:  # the parsers recurse once per nesting level
        raise ConfigError(f"{path}: nested too deeply to be a parameter file") from None
    if data is None:  # not `or {}`: a file holding `0` or `[]` is not an empty table
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a table of parameter groups")
    return data


def params_to_dict(params: Any) -> dict[str, Any]:
    """A JSON-ready nested dict of a parameter dataclass (tuples become lists)."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple | list):
            return [plain(x) for x in v]
        return v

    return typing.cast(dict[str, Any], plain(params))
