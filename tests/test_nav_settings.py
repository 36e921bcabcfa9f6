"""The navigation layer's parameter classes default to the configuration's defaults: a
no-argument ``FollowerParams()``, ``RecoveryParams()`` or ``Costmap()`` behaves as the
navigator a run builds from ``Config()``."""

from tb_explore.config import Config
from tb_explore.control.nav import Costmap, FollowerParams
from tb_explore.control.nav.recovery import RecoveryParams
from tb_explore.control.nav.settings import costmap_from_config, follower_params, recovery_params


def test_follower_and_recovery_defaults_are_the_config_defaults():
    cfg = Config()
    assert FollowerParams() == follower_params(cfg)
    assert RecoveryParams() == recovery_params(cfg)


def test_costmap_defaults_are_the_config_defaults():
    built, bare = costmap_from_config(Config()), Costmap()
    assert bare.inflation == built.inflation
    for name in ("occupied_value", "free_value", "obstacle_memory", "bump_halfwidth", "bump_depth"):
        assert getattr(bare, name) == getattr(built, name), name
