"""Strict config parsing: unknown keys, types and nested dataclasses name the dotted key."""

from dataclasses import dataclass, field
from typing import Literal, Optional

import pytest

from envs.common.config import ConfigError, from_mapping, require, to_mapping
from envs.common.stats import episode_seeds, summarise


@dataclass(frozen=True)
class Inner:
    lr: float = 1e-3
    layers: tuple[int, ...] = (64, 64)

    def __post_init__(self):
        require(self.lr > 0, "lr", self.lr, "must be > 0")


@dataclass(frozen=True)
class Outer:
    name: Literal["a", "b"] = "a"
    steps: int = 10
    flag: bool = False
    limit: Optional[int] = None
    pair: tuple[int, float] = (1, 2.0)
    inner: Inner = field(default_factory=Inner)


def test_builds_nested_and_converts_lists_to_tuples():
    cfg = from_mapping(Outer, {"name": "b", "inner": {"lr": 1, "layers": [8, 4]}, "pair": [3, 4]})
    assert cfg.inner == Inner(lr=1.0, layers=(8, 4))
    assert isinstance(cfg.inner.lr, float) and cfg.pair == (3, 4.0)
    assert to_mapping(cfg)["inner"]["layers"] == [8, 4]


@pytest.mark.parametrize(
    "data, match",
    [
        ({"stepz": 1}, "unknown config key 'x.stepz'"),
        ({"inner": {"lrr": 1}}, "unknown config key 'x.inner.lrr'"),
        ({"steps": "10"}, "x.steps: expected an integer"),
        ({"steps": True}, "x.steps: expected an integer"),
        ({"flag": 1}, "x.flag: expected true/false"),
        ({"name": "c"}, "x.name: 'c' is not one of"),
        ({"inner": {"lr": -1}}, "x.inner.lr: -1.0 must be > 0"),
        ({"inner": {"layers": [8, "x"]}}, r"x.inner.layers\[1\]"),
        ({"pair": [1]}, "x.pair: expected 2 items"),
        ({"limit": 1.5}, "x.limit"),
    ],
)
def test_errors_name_the_dotted_key(data, match):
    with pytest.raises(ConfigError, match=match):
        from_mapping(Outer, data, prefix="x")


def test_yaml_11_exponent_strings_are_numbers_for_float_fields():
    assert from_mapping(Inner, {"lr": "3e-4"}).lr == pytest.approx(3e-4)
    with pytest.raises(ConfigError, match="lr: expected a number"):
        from_mapping(Inner, {"lr": "fast"})
    with pytest.raises(ConfigError, match="steps: expected an integer"):
        from_mapping(Outer, {"steps": "1e3"})


def test_optional_accepts_none():
    assert from_mapping(Outer, {"limit": None}).limit is None
    assert from_mapping(Outer, {"limit": 3}).limit == 3


def test_episode_seeds_are_deterministic_and_distinct():
    a = episode_seeds(0, 50)
    assert a == episode_seeds(0, 50) and len(set(a)) == 50
    assert a[:10] == episode_seeds(0, 10)
    assert set(a).isdisjoint(episode_seeds(1, 50))


def test_summarise_mean_std():
    m = summarise([{"x": 1.0}, {"x": 3.0}])
    assert m == {"x": {"mean": 2.0, "std": 1.0, "n": 2}}
