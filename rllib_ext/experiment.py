"""Experiment YAML files: loading, ``--set`` overrides and strict validation.

A config file is a mapping of top-level *sections*. Every section has a
parser registered in :data:`SECTIONS`; an unknown section, an unknown key
inside one or a bad value is a :class:`ConfigError` naming the dotted key.
The ``env`` section is shared by every command::

    env:
      name: maintenance          # envs.registry.ENV_PACKAGES
      config: {topology: star}   # fields of that env's config dataclass

Training issues register further sections (algorithm, training, tune, ...)
with :func:`register_section`.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from envs.common.config import ConfigError
from envs.registry import make_env_config

SectionParser = Callable[[Any, "dict[str, Any]"], Any]


@dataclass(frozen=True)
class EnvSection:
    """The ``env`` section: which simulator, and its validated config."""

    name: str
    """Registered simulator name (``envs.registry.ENV_PACKAGES``)."""
    config: Any
    """That simulator's frozen config dataclass."""


def _parse_env(value: Any, raw: dict[str, Any]) -> EnvSection:
    if not isinstance(value, Mapping):
        raise ConfigError(f"env: expected a mapping with 'name' and 'config', got {value!r}")
    unknown = [k for k in value if k not in ("name", "config")]
    if unknown:
        raise ConfigError(f"unknown config key 'env.{unknown[0]}' (valid keys of env: ['config', 'name'])")
    if "name" not in value:
        raise ConfigError("env.name: missing; name the simulator (e.g. maintenance)")
    name = value["name"]
    if not isinstance(name, str):
        raise ConfigError(f"env.name: expected a string, got {name!r}")
    return EnvSection(name=name, config=make_env_config(name, value.get("config") or {}, prefix="env.config"))


#: Top-level section name -> (parser, required).
SECTIONS: dict[str, tuple[SectionParser, bool]] = {"env": (_parse_env, True)}


def register_section(name: str, parser: SectionParser, required: bool = False) -> None:
    """Allow a top-level section ``name`` in experiment files, parsed by ``parser(value, raw)``."""
    SECTIONS[name] = (parser, required)


@dataclass(frozen=True)
class Experiment:
    """A validated experiment file: ``sections[name]`` is each parsed section."""

    path: Path | None
    raw: dict[str, Any]
    sections: dict[str, Any] = field(default_factory=dict)

    @property
    def env(self) -> EnvSection:
        return self.sections["env"]


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"a.b.c=VALUE"`` -> (["a", "b", "c"], yaml.safe_load(VALUE))."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected dotted.key=value")
    key, _, value = text.partition("=")
    parts = key.strip().split(".")
    if not all(parts):
        raise ConfigError(f"--set {text!r}: empty component in key {key!r}")
    try:
        parsed = yaml.safe_load(value) if value.strip() else None
    except yaml.YAMLError as err:
        raise ConfigError(f"--set {text!r}: value is not valid YAML ({err})") from None
    return parts, parsed


def _set_dotted(tree: dict[str, Any], parts: list[str], value: Any, what: str) -> None:
    node = tree
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        elif not isinstance(child, dict):
            raise ConfigError(f"{what}: {'.'.join(parts[: i + 1])} is not a mapping")
        node = child
    node[parts[-1]] = value


def apply_overrides(raw: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """A copy of ``raw`` with each ``dotted.key=value`` override applied (values parsed as YAML)."""
    out = copy.deepcopy(raw)
    for text in overrides:
        parts, value = parse_override(text)
        _set_dotted(out, parts, value, f"--set {text!r}")
    return out


def apply_grid(raw: dict[str, Any], point: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``raw`` with one ``tune.grid`` point applied: dotted key -> value (already parsed)."""
    out = copy.deepcopy(raw)
    for key, value in point.items():
        _set_dotted(out, key.split("."), copy.deepcopy(value), f"tune.grid key {key!r}")
    return out


def validate(raw: Mapping[str, Any], path: Path | None = None) -> Experiment:
    """Parse every section of ``raw``; ConfigError on unknown or invalid keys."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{path or 'config'}: the top level must be a mapping of sections, got {type(raw).__name__}")
    unknown = [k for k in raw if k not in SECTIONS]
    if unknown:
        raise ConfigError(f"unknown config key {unknown[0]!r} (valid top-level sections: {sorted(SECTIONS)})")
    for name, (_, required) in SECTIONS.items():
        if required and name not in raw:
            raise ConfigError(f"{name}: missing required section")
    raw = dict(raw)
    sections = {name: SECTIONS[name][0](value, raw) for name, value in raw.items()}
    return Experiment(path=path, raw=raw, sections=sections)


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; ConfigError naming the path if missing or malformed."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: config file not found")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{p}: not valid YAML ({err})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the top level must be a mapping of sections")
    return data


def load_experiment(path: str | Path, overrides: Sequence[str] = ()) -> Experiment:
    """Load, override and validate an experiment file."""
    raw = apply_overrides(load_yaml(path), overrides)
    return validate(raw, Path(path))
