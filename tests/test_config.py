"""The configuration tree: defaults, YAML loading and one-line errors with suggestions."""

import math

import pytest

from tb_explore.config import Config, config_from_dict, load_config, with_overrides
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
        ({"random_walk": {"scan_chance": 1.5}}, "between 0 and 1"),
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
    cfg = with_overrides(Config(), {"frontier.gain_weight": 0.9})
    assert cfg.frontier.gain_weight == 0.9
    with pytest.raises(ConfigError, match="did you mean 'random_walk.scan_chance'"):
        with_overrides(Config(), {"random_walk.scan_chanse": 0.2})


def test_exponent_numbers_yaml_reads_as_strings_are_accepted(tmp_path):
    """YAML 1.1 reads 1e-3 (no dot) as a string: float keys accept it; words stay errors."""
    path = tmp_path / "c.yaml"
    path.write_text("frontier:\n  interior_penalty: 1e-3\nlimits:\n  linear_accel: 5E-1\n")
    cfg = load_config(path)
    assert cfg.frontier.interior_penalty == 1e-3 and cfg.limits.linear_accel == 0.5
    with pytest.raises(ConfigError, match="expected a number"):
        config_from_dict({"limits": {"max_linear": "1e"}})
