"""The configuration tree: defaults, YAML loading and one-line errors with suggestions."""

import dataclasses
import math
import typing

import pytest

from tb_explore import config
from tb_explore.config import (
    ACUTE_ANGLE,
    DEPTH_RATE,
    FINITE,
    FLOOR_MARGIN,
    FRACTION,
    NEGATIVE,
    NON_NEGATIVE,
    POSITIVE,
    RIGHT_ANGLE_OPEN,
    SHARE,
    Bounds,
    Config,
    ScanMatchConfig,
    config_from_dict,
    key_bounds,
    load_config,
    with_overrides,
)
from tb_explore.errors import ConfigError


def test_defaults_are_the_contest_figures():
    """The defaults are the contest's caps and the seed team's constants."""
    cfg = Config()
    assert cfg.limits.max_linear == 0.25 and cfg.limits.slow_linear == 0.1
    assert cfg.limits.max_angular == pytest.approx(math.pi / 6)
    assert cfg.random_walk.explore_step == 0.75 and cfg.random_walk.scan_chance == 0.3
    assert cfg.scan.scan_height == 10 and cfg.scan.range_min == 0.45
    assert cfg.run.time_limit == 900.0


def test_yaml_overrides_nested_keys(tmp_path):
    """A YAML file sets any constant; the rest keep their defaults."""
    path = tmp_path / "c.yaml"
    path.write_text("limits:\n  max_linear: 0.2\nrandom_walk:\n  scan_steps: 8\n")
    cfg = load_config(path)
    assert cfg.limits.max_linear == 0.2 and cfg.random_walk.scan_steps == 8
    assert cfg.limits.slow_linear == 0.1


@pytest.mark.parametrize(
    "data, needle",
    [
        ({"limts": {}}, "did you mean 'limits'"),
        ({"limits": {"max_lineer": 0.2}}, "did you mean 'limits.max_linear'"),
        ({"limits": {"max_linear": "fast"}}, "expected a number"),
        ({"limits": {"max_linear": -1}}, "must be positive"),
        ({"limits": {"max_linear": float("nan")}}, "finite"),
        ({"random_walk": {"scan_chance": 1.5}}, "above 0 and at most 1"),
        ({"explore": {"interior_share": 1.5}}, "between 0 and 1"),
        ({"mapper": {"l_free": 0.0}}, "'mapper.l_free': must be negative"),
        ({"mapper": {"grazing_from": 90.0}}, "'mapper.grazing_from': must be from 0 up to"),
        ({"random_walk": {"scan_steps": 2.5}}, "integer"),
        ({"limits": 3}, "mapping"),
        ({"limits": {"slow_linear": 0.3}}, "must not exceed"),
        ({"sim": {"control_hz": 7}}, "divide"),
    ],
)
def test_bad_keys_and_values_are_one_line_errors(data, needle):
    """Every bad key or value names itself in one line."""
    with pytest.raises(ConfigError, match=needle) as exc:
        config_from_dict(data)
    assert "\n" not in str(exc.value)


def test_bad_yaml_and_missing_file(tmp_path):
    """Unreadable files are one-line errors naming the file."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("limits: [unclosed\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_config(bad)
    with pytest.raises(ConfigError, match="nope.yaml"):
        load_config(tmp_path / "nope.yaml")


def test_dotted_overrides_are_validated():
    """Sweep parameters use dotted keys, validated like the YAML."""
    cfg = with_overrides(Config(), {"explore.gain_weight": 0.9})
    assert cfg.explore.gain_weight == 0.9
    with pytest.raises(ConfigError, match="did you mean 'random_walk.scan_chance'"):
        with_overrides(Config(), {"random_walk.scan_chanse": 0.2})


def test_exponent_numbers_yaml_reads_as_strings_are_accepted(tmp_path):
    """YAML 1.1 reads 1e-3 (no dot) as a string: float keys accept it; words stay errors."""
    path = tmp_path / "c.yaml"
    path.write_text("explore:\n  interior_penalty: 1e-3\nlimits:\n  linear_accel: 5E-1\n")
    cfg = load_config(path)
    assert cfg.explore.interior_penalty == 1e-3 and cfg.limits.linear_accel == 0.5
    with pytest.raises(ConfigError, match="expected a number"):
        config_from_dict({"limits": {"max_linear": "1e"}})


def _numeric_keys(cls: typing.Any = Config, prefix: str = "") -> list[str]:
    """Every numeric leaf of the config tree (nested sections such as ``nav.follower``
    included), dotted."""
    keys = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            keys += _numeric_keys(hints[f.name], f"{prefix}{f.name}.")
        elif prefix and hints[f.name] in (float, int):
            keys.append(f"{prefix}{f.name}")
    return keys


def _default(key: str) -> typing.Any:
    """The default value of the dotted ``key``."""
    node: typing.Any = Config()
    for part in key.split("."):
        node = getattr(node, part)
    return node


def _nested(key: str, value: typing.Any) -> dict[str, typing.Any]:
    """``{'a': {'b': value}}`` for the dotted ``key`` ``'a.b'``."""
    data: typing.Any = value
    for part in reversed(key.split(".")):
        data = {part: data}
    return data


# Every key whose range is not the default (positive), and its range.
EXPECTED_BOUNDS = {
    "record.epoch": Bounds(
        "must be from 0 up to 2**31 - 1e6 s", low=0.0, high=2**31 - 1e6, low_closed=True
    ),
    "sim.wheel_ramp": NON_NEGATIVE,
    "mapper.size": NON_NEGATIVE,  # 0: fitted to the world
    "mapper.fit_margin": NON_NEGATIVE,
    "explore.search_radius": NON_NEGATIVE,  # 0: the whole map
    "limits.linear_deadband": NON_NEGATIVE,
    "limits.angular_deadband": NON_NEGATIVE,
    "mapper.l_free": NEGATIVE,
    "mapper.l_min": NEGATIVE,
    "mapper.occupied_threshold": FRACTION,
    "mapper.free_threshold": FRACTION,
    "mapper.push_max_incidence": RIGHT_ANGLE_OPEN,
    "mapper.grazing_from": RIGHT_ANGLE_OPEN,
    "mapper.grazing_weight": FRACTION,
    "scan_match.gain": FRACTION,
    "scan_match.search_cells": NON_NEGATIVE,
    "scan_match.max_incidence_deg": ACUTE_ANGLE,
    "scan_match.min_normal_agreement": FRACTION,
    "random_walk.scan_chance": FRACTION,
    "random_walk.min_deflection_deg": FINITE,
    "random_walk.deflection_weight": FINITE,
    "explore.commit_ratio": FRACTION,
    "explore.interior_share": SHARE,
    "explore.interior_patience": NON_NEGATIVE,  # 0: never given up
    "explore.interior_min_growth": SHARE,
    "depth_layer.rate_hz": DEPTH_RATE,
    "depth_image.rate_hz": DEPTH_RATE,
    "depth_layer.floor_margin": FLOOR_MARGIN,
}


def test_each_key_has_its_own_bounds():
    """The bounds are declared per dotted key: exactly the listed keys have their own, every
    other numeric key must be positive; every default lies within its key's bounds."""
    keys = _numeric_keys()
    assert len(keys) > 100
    declared = {k: key_bounds(k) for k in keys if key_bounds(k) != POSITIVE}
    assert declared == EXPECTED_BOUNDS
    assert "nav.follower.lookahead" in keys and "explore.commit_ratio" in keys
    for key in keys:
        assert key_bounds(key).admits(_default(key)), key
    with pytest.raises(ConfigError, match="no numeric config key 'mapper.bump_sticky'"):
        key_bounds("mapper.bump_sticky")


def _outside(bounds: Bounds) -> float:
    """A finite value ``bounds`` refuses (FINITE refuses none: NaN stands in)."""
    if bounds.low is not None:
        return bounds.low if not bounds.low_closed else bounds.low - 1.0
    if bounds.high is not None:
        return bounds.high if not bounds.high_closed else bounds.high + 1.0
    return math.nan


@pytest.mark.parametrize("key", _numeric_keys())
def test_every_numeric_key_refuses_out_of_range_in_one_line_naming_it(key):
    """A value outside a key's bounds is one line naming the dotted key and the rule."""
    bounds = key_bounds(key)
    value = _outside(bounds)
    if isinstance(_default(key), int):
        if math.isnan(value):
            pytest.skip("an integer is always finite")
        value = int(value)
    with pytest.raises(ConfigError) as exc:
        config_from_dict(_nested(key, value))
    text = str(exc.value)
    assert "\n" not in text and f"config key '{key}'" in text
    assert (bounds.rule if not math.isnan(value) else "finite") in text


@dataclasses.dataclass(frozen=True)
class _Other:
    """A section whose keys share leaf names with keys of other sections."""

    gain: float = 0.5  # like scan_match.gain (a fraction there)
    l_free: float = 1.0  # like mapper.l_free (negative there)
    interior_share: float = 2.0  # like explore.interior_share (0 to 1 there)


@dataclasses.dataclass(frozen=True)
class _Tree:
    scan_match: ScanMatchConfig = dataclasses.field(default_factory=ScanMatchConfig)
    other: _Other = dataclasses.field(default_factory=_Other)


def test_a_leaf_name_does_not_carry_another_sections_rule():
    """Bounds belong to a field, not to its leaf name: 'other.gain' is a plain positive
    number although 'scan_match.gain' must be at most 1."""
    tree = config._build(_Tree, {"other": {"gain": 2.0, "l_free": 3.0, "interior_share": 5.0}}, "")
    assert (tree.other.gain, tree.other.l_free, tree.other.interior_share) == (2.0, 3.0, 5.0)
    with pytest.raises(ConfigError, match="'other.l_free': must be positive"):
        config._build(_Tree, {"other": {"l_free": -1.0}}, "")
    with pytest.raises(ConfigError, match="'scan_match.gain': must be above 0 and at most 1"):
        config._build(_Tree, {"scan_match": {"gain": 2.0}}, "")


def test_yaml_reader_and_shorten_are_public(tmp_path):
    """read_yaml_file and shorten serve the sweep files too: one-line errors naming the file
    and its kind; shorten folds white space and cuts to the limit."""
    path = tmp_path / "s.yaml"
    path.write_text("a: 1\nb: [2, 3]\n")
    assert config.read_yaml_file(path, "sweep file") == {"a": 1, "b": [2, 3]}
    with pytest.raises(ConfigError, match="sweep file '.*nope.yaml' not found"):
        config.read_yaml_file(tmp_path / "nope.yaml", "sweep file")
    assert config.shorten("a\n  b\tc") == "a b c"
    assert config.shorten("x" * 50, 10) == "xxxxxxx..."


@pytest.mark.parametrize("old", sorted(config.MOVED_KEYS))
def test_a_moved_key_is_refused_naming_its_new_key(old: str) -> None:
    """Every key that moved out of ``frontier`` (issue 30) is refused in one line that
    names its new key exactly, from a YAML mapping and as a dotted override."""
    new = config.MOVED_KEYS[old]
    want = f"unknown config key '{old}'; did you mean '{new}'?"
    with pytest.raises(ConfigError) as exc:
        config_from_dict(_nested(old, 1))
    assert str(exc.value) == want
    with pytest.raises(ConfigError) as exc:
        with_overrides(Config(), {old: 1})
    assert str(exc.value) == want
    with pytest.raises(ConfigError, match=f"did you mean '{new}'"):
        key_bounds(old)
    # the new key exists and keeps the old default
    node: typing.Any = Config()
    for part in new.split("."):
        node = getattr(node, part)
    assert isinstance(node, (int, float))


def _nested(dotted: str, value: object) -> dict:
    """{'a': {'b': value}} for 'a.b' (a YAML mapping of a dotted key)."""
    out: dict = {}
    node = out
    *parents, leaf = dotted.split(".")
    for part in parents:
        node = node.setdefault(part, {})
    node[leaf] = value
    return out


@pytest.mark.parametrize("old", sorted(config.REMOVED_KEYS))
def test_a_removed_key_is_refused_saying_what_replaced_it(old: str) -> None:
    """The watchdog's keys are refused in one line that names what does their job now."""
    want = f"unknown config key '{old}'; removed: {config.REMOVED_KEYS[old]}"
    with pytest.raises(ConfigError) as exc:
        config_from_dict(_nested(old, 1))
    assert str(exc.value) == want
    with pytest.raises(ConfigError) as exc:
        with_overrides(Config(), {old: 1})
    assert str(exc.value) == want
    assert "nav.progress.no_progress_timeout" in want


def test_the_navigator_and_explore_sections_are_nested_keys() -> None:
    """``nav.*`` sections take dotted overrides, YAML mappings and bounds like any other."""
    cfg = with_overrides(Config(), {"nav.follower.lookahead": 0.5, "explore.gain_weight": 1.0})
    assert cfg.nav.follower.lookahead == 0.5 and cfg.explore.gain_weight == 1.0
    assert (
        config_from_dict({"nav": {"goal": {"goal_tolerance": 0.3}}}).nav.goal.goal_tolerance == 0.3
    )
    with pytest.raises(ConfigError, match="did you mean 'nav.follower.lookahead'"):
        config_from_dict({"nav": {"follower": {"lookahed": 0.5}}})
    assert key_bounds("nav.follower.lookahead") == POSITIVE
    assert key_bounds("explore.commit_ratio") == FRACTION
