"""The Gymnasium environment: API conformance, seeding, caps, episode ends, reward, picture."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.error import ResetNeeded  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.wrappers import TimeLimit  # noqa: E402

from tb_explore.envs import ENV_ID, default_max_episode_steps, register_envs  # noqa: E402
from tb_explore.envs.summary import EpisodeSummary  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "gym_random_policy.py"


@pytest.fixture
def make_env():
    """gymnasium.make for tb_explore/Explore-v0 on the practice arena; closes what it made."""
    made = []

    def make(**kwargs):
        kwargs.setdefault("world", "practice")
        env = gym.make(ENV_ID, **kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


def rollout(env, seed, n, action_seed=7):
    """Observations, rewards and infos of ``n`` steps of seeded random actions after
    ``reset(seed=seed)``."""
    rng = np.random.default_rng(action_seed)
    space = env.action_space
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], [info]
    for _ in range(n):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(space.low, space.high))
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        assert not (terminated or truncated)
    return observations, rewards, infos


def same_observations(a, b):
    return all(
        x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
        for x, y in zip(a, b, strict=True)
    )


def test_register_envs_is_idempotent():
    """Registering again changes nothing and warns about nothing."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert register_envs() is True
        assert register_envs() is True
    assert gym.spec(ENV_ID).entry_point == "tb_explore.envs.explore:ExploreEnv"


def test_check_env_passes_without_warnings(make_env):
    """Gymnasium's own checker (spaces, seeding, determinism, render, close) warns nothing."""
    env = make_env(time_limit=30.0, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", ResourceWarning)  # the interpreter's, not the env's
        check_env(env.unwrapped)


def test_spaces_and_observation_encoding(make_env):
    """Action caps from the config; a beam without a return reads ``no_return``, never NaN;
    odometry and bumpers as documented; the map on request equals the robot's map."""
    env = make_env(time_limit=10.0, include_map=True, no_return=10.0)
    space = env.action_space
    assert np.allclose(space.high, [0.25, math.pi / 6]) and np.allclose(space.low, -space.high)
    obs, _ = env.reset(seed=0)
    session = env.unwrapped.session
    for _ in range(5):
        obs, *_ = env.step(np.array([0.1, 0.2], np.float32))
    assert obs in env.observation_space
    raw = session.last_scan.ranges
    assert raw.shape == obs["scan"].shape == (640,) and np.isnan(raw).any()
    assert np.array_equal(obs["scan"][np.isnan(raw)], np.full(np.isnan(raw).sum(), 10.0))
    assert np.array_equal(obs["scan"][~np.isnan(raw)], raw[~np.isnan(raw)])
    pose = session.record.rows[-1]
    assert obs["odom"][0] != 0.0 and obs["odom"].dtype == np.float32
    assert obs["odom"][3] == pytest.approx(0.1, abs=0.02)  # v [m/s]
    assert abs(obs["odom"][0] - pose[10]) < 0.05  # the map-frame pose, as recorded
    assert obs["bumpers"].dtype == np.int8 and not obs["bumpers"].any()
    assert np.array_equal(obs["map"], session.grid_msg.data)
    angles = env.unwrapped.scan_angles
    assert angles[0] < 0 < angles[-1]  # index 0 is the robot's right


def test_reset_reproducible_bit_for_bit(make_env):
    """Same seed: identical observations, rewards and infos over 50 steps, in a new
    environment too. The simulator has no noise: with a fixed start, another seed gives
    the same episode."""
    env = make_env(time_limit=30.0)
    obs_a, rew_a, info_a = rollout(env, 5, 50)
    obs_b, rew_b, info_b = rollout(env, 5, 50)
    assert same_observations(obs_a, obs_b) and rew_a == rew_b and info_a == info_b
    assert sum(rew_a) > 0.0  # the map grew: the comparison is not of empty episodes
    obs_c, rew_c, _ = rollout(make_env(time_limit=30.0), 5, 50)
    assert same_observations(obs_a, obs_c) and rew_a == rew_c
    obs_d, rew_d, _ = rollout(env, 6, 50)
    assert same_observations(obs_a, obs_d) and rew_a == rew_d


def test_random_start_follows_the_seed(make_env):
    """start='random': the seed picks the pose; the same seed the same pose and episode."""
    env = make_env(time_limit=30.0, start="random")
    obs_a, rew_a, _ = rollout(env, 11, 20)
    start_a = env.unwrapped.session.start
    obs_b, rew_b, _ = rollout(env, 11, 20)
    assert env.unwrapped.session.start == start_a
    assert same_observations(obs_a, obs_b) and rew_a == rew_b
    obs_c, _, _ = rollout(env, 12, 0)
    start_c = env.unwrapped.session.start
    assert math.hypot(start_c.x - start_a.x, start_c.y - start_a.y) > 0.05
    assert not np.array_equal(obs_a[0]["odom"], obs_c[0]["odom"])
    truth = env.unwrapped.truth
    xmin, xmax, ymin, ymax = truth.extent
    assert xmin < start_c.x < xmax and ymin < start_c.y < ymax


def test_reset_option_start(make_env):
    """reset(options={'start': ...}) places the robot there for that episode only."""
    env = make_env(time_limit=10.0)
    obs, info = env.reset(seed=0, options={"start": (0.5, -0.5, 1.0)})
    start = env.unwrapped.session.start
    assert (start.x, start.y, start.theta) == (0.5, -0.5, 1.0)
    assert obs["odom"][0] == pytest.approx(0.5, abs=1e-3)
    env.reset(seed=0)
    assert env.unwrapped.session.start == env.unwrapped.default_start
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"goal": 1})


def test_two_metres_per_second_is_capped(make_env):
    """Actions far outside the space (2 rad/s, then 2 m/s) move the base at no more than the
    contest caps + 2% on ground truth: the governor, not the env, caps them. The spin maps
    the surroundings first, so the drive runs in the free zone up to its 0.25 m/s cap."""
    env = make_env(time_limit=30.0, start=(0.0, 0.0, 1.0))
    env.reset(seed=0)
    for _ in range(130):  # a full turn at pi/6 rad/s
        env.step(np.array([0.0, 2.0]))
    record = env.unwrapped.session.record
    assert 0.45 < record.max_w <= math.pi / 6 * 1.02
    n_spin = len(record.true_speeds)
    for _ in range(60):
        _, _, terminated, truncated, info = env.step(np.array([2.0, 0.0]))
        assert info["cmd_v"] <= 0.25
    driving = record.true_speeds[n_spin:]
    assert max(driving) <= 0.25 * 1.02
    assert max(driving) > 0.2  # it reached the free-zone cap: the cap was what held it
    assert record.contact_time == 0.0 and info["distance"] > 1.0


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.1], "fast"])
def test_bad_action_is_refused(make_env, bad):
    """A non-finite or misshapen action raises ValueError in one line."""
    env = make_env(time_limit=10.0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be"):
        env.step(bad)


def test_truncated_at_time_limit_with_summary(make_env):
    """time_limit 2 s: 20 steps, the 20th truncated (not terminated) with the summary; a
    further step needs a reset."""
    env = make_env(time_limit=2.0)
    env.reset(seed=4)
    flags = [env.step(np.zeros(2, np.float32))[2:] for _ in range(20)]
    assert all(not t and not tr for t, tr, _ in flags[:-1])
    terminated, truncated, info = flags[-1]
    assert truncated and not terminated
    summary = info["summary"]
    assert summary["stop_reason"] == "time_limit" and summary["sim_time_s"] == 2.0
    assert summary["strategy"] == "gym" and summary["coverage"] == round(info["coverage"], 4)
    assert summary["seed"] == 4
    assert len(env.unwrapped.session.record.rows) == 21  # ticks 0..20, as run_contest records
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(2, np.float32))
    env.reset()  # and the env starts over
    assert env.step(np.zeros(2, np.float32))[3] is False


def test_terminated_when_explored(make_env):
    """Coverage reaching explored_coverage terminates (not truncates) with stop_reason
    'explored'."""
    env = make_env(time_limit=30.0, explored_coverage=0.02)
    env.reset(seed=0)
    steps = 0
    terminated = truncated = False
    while not (terminated or truncated) and steps < 300:
        _, _, terminated, truncated, info = env.step(np.array([0.0, 0.5], np.float32))
        steps += 1
    assert terminated and not truncated
    assert info["coverage"] >= 0.02
    assert info["summary"]["stop_reason"] == "explored"
    assert info["summary"]["explored_time_s"] == pytest.approx(info["t"])


def test_reward_is_free_area_gain_less_bump_penalty(make_env):
    """The rewards add up to the mapped truly-free area gained, less the penalty per press;
    driving into the wall ahead presses a bumper."""
    env = make_env(time_limit=60.0, bump_penalty=2.5)
    _, info0 = env.reset(seed=0)
    total = 0.0
    for _ in range(400):
        _, reward, terminated, truncated, info = env.step(np.array([0.25, 0.0], np.float32))
        total += reward
        if info["bumper_events"] >= 1 and info["bumps"] == 0:
            break
    assert info["bumper_events"] >= 1
    expected = info["free_area"] - info0["free_area"] - 2.5 * info["bumper_events"]
    assert total == pytest.approx(expected, abs=1e-9)
    assert info["free_area"] == pytest.approx(
        info["coverage"] * env.unwrapped.session.scorer.covered_region.sum() * 0.05**2
    )


def test_render_rgb_array(make_env):
    """The picture: uint8 H x W x 3 covering the world plus its margin, the robot drawn."""
    env = make_env(time_limit=10.0, render_mode="rgb_array", render_scale=3)
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([0.1, 0.0], np.float32))
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    xmin, xmax, ymin, ymax = env.unwrapped.truth.extent
    assert img.shape[1] == pytest.approx((xmax - xmin + 0.5) / 0.05 * 3, abs=6)
    assert img.shape[0] == pytest.approx((ymax - ymin + 0.5) / 0.05 * 3, abs=6)
    from tb_explore.viz.env_render import ROBOT_RGB

    assert (img == ROBOT_RGB).all(axis=2).sum() > 50
    assert env.render() is not img  # a new array each call


def test_map_picture_on_a_tiny_grid():
    """Known cells: free white, occupied black, unknown and undecided grey, +y up, the robot
    disc where its pose is."""
    from tb_explore.msgs import Header, MapMetaData, OccupancyGrid, Pose2D
    from tb_explore.viz import env_render as er

    data = np.full((4, 6), -1, np.int8)
    data[0, :] = 0  # the lowest row free
    data[0, 5] = 100  # occupied, lower right
    data[1, 0] = 50  # undecided
    info = MapMetaData(resolution=0.5, width=6, height=4, origin=Pose2D(0.0, 0.0, 0.0))
    grid = OccupancyGrid(Header(0.0, "map"), info, data)
    img = er.map_picture(grid, scale=2)
    assert img.shape == (8, 12, 3) and img.dtype == np.uint8
    assert tuple(img[7, 0]) == er.FREE_RGB and tuple(img[6, 9]) == er.FREE_RGB  # bottom row
    assert tuple(img[7, 11]) == er.OCCUPIED_RGB
    assert tuple(img[5, 0]) == er.UNKNOWN_RGB and tuple(img[0, 0]) == er.UNKNOWN_RGB
    with_robot = er.map_picture(grid, scale=2, pose=Pose2D(1.5, 1.5, 0.0), robot_radius=0.6)
    assert tuple(with_robot[3, 6]) == er.ROBOT_RGB  # 4 px/m: (1.625, 1.125) m, 0.4 m away
    assert tuple(with_robot[1, 7]) == er.HEADING_RGB  # ahead (+x) of the centre
    assert tuple(with_robot[0, 0]) == er.UNKNOWN_RGB


def test_close_twice_and_without_reset(make_env):
    """close() is safe before a reset and twice after one."""
    env = make_env(time_limit=5.0)
    env.close()
    env.reset(seed=0)
    env.close()
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"time_limit": 0.0}, "time_limit"),
        ({"explored_coverage": 1.5}, "explored_coverage"),
        ({"start": (0, "a", 0)}, "start"),
        ({"no_return": -1.0}, "no_return"),
        ({"render_mode": "ansi"}, "render_mode"),
        ({"render_scale": 0}, "render_scale"),
    ],
)
def test_bad_keywords_are_refused(kwargs, match):
    """A bad keyword is one ValueError when the environment is made."""
    from tb_explore.envs import ExploreEnv

    with pytest.raises(ValueError, match=match):
        ExploreEnv(world="practice", **kwargs)


@pytest.mark.slow
@pytest.mark.parametrize("module", ["tb_explore", "tb_explore.envs"])
def test_make_with_module_prefix_in_a_fresh_process(module):
    """'<module>:tb_explore/Explore-v0' makes the env with no import of one's own (Gymnasium
    1.x imports the module named before the colon, which registers the environment)."""
    code = (
        "import gymnasium as gym; "
        f"env = gym.make('{module}:tb_explore/Explore-v0', world='practice', "
        "time_limit=1.0); obs, _ = env.reset(seed=0); print(sorted(obs)); env.close()"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    assert out.stdout.strip() == "['bumpers', 'odom', 'scan']"


@pytest.mark.slow
@pytest.mark.parametrize("extra", [[], ["--random"]])
def test_example_runs(extra):
    """examples/gym_random_policy.py runs an episode to its time limit and prints its score."""
    out = subprocess.run(
        [sys.executable, str(EXAMPLE), "--time-limit", "3", *extra],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert "stop time_limit at 3.0 s" in out.stdout


def test_a_failed_reset_leaves_no_episode_to_step(make_env):
    """After a reset that raises (a start outside the world), step, render and scan_angles
    raise ResetNeeded, not the closed simulator's error; the next good reset works."""
    from tb_explore.errors import StartPoseError

    env = make_env(time_limit=5.0, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    with pytest.raises(StartPoseError):
        env.reset(options={"start": (100.0, 100.0, 0.0)})
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(2, np.float32))
    with pytest.raises(ResetNeeded):
        env.render()
    with pytest.raises(ResetNeeded):
        _ = env.unwrapped.scan_angles
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.step(np.zeros(2, np.float32))


def sb3_would_warn(space) -> bool:
    """stable-baselines3's check_env condition for its action-space warnings: a Box must be
    symmetric, exactly [-1, 1] and float32 (SB3 itself is not a test dependency)."""
    return bool(
        np.any(np.abs(space.low) != np.abs(space.high))
        or np.any(space.low != -1)
        or np.any(space.high != 1)
        or space.dtype != np.dtype(np.float32)
    )


def test_registered_step_limit_is_the_default_time_limit(make_env):
    """max_episode_steps is 900 s x 10 Hz, the env's own default limit: the env's truncation
    and TimeLimit's fall on the same step. gym.make puts EpisodeSummary outside TimeLimit."""
    from tb_explore.config import Config

    cfg = Config()
    assert default_max_episode_steps() == 9000 == cfg.run.time_limit * cfg.sim.control_hz
    assert gym.spec(ENV_ID).max_episode_steps == 9000
    env = make_env()
    assert env.spec.max_episode_steps == env.unwrapped.max_steps == 9000
    assert isinstance(env, EpisodeSummary) and isinstance(env.env, TimeLimit)
    remade = gym.make(env.spec)  # the spec round trip applies the wrapper once
    try:
        assert isinstance(remade, EpisodeSummary) and not isinstance(remade.env, EpisodeSummary)
    finally:
        remade.close()


def test_env_and_time_limit_truncate_together_with_summary(make_env):
    """time_limit 2 s and max_episode_steps 20 (the default's case, scaled down): the 20th
    step is truncated by both, with the env's own summary."""
    env = make_env(time_limit=2.0, max_episode_steps=20)
    env.reset(seed=1)
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert truncated and not terminated
    assert info["summary"]["stop_reason"] == "time_limit"
    assert info["summary"]["sim_time_s"] == info["summary"]["time_limit_s"] == 2.0


def test_shorter_max_episode_steps_ends_with_summary(make_env):
    """max_episode_steps=15 under the env's 900 s: Gymnasium's TimeLimit truncates step 15
    and that step's info carries the summary of a 1.5 s run; no warning for a chosen limit."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = make_env(max_episode_steps=15)
    env.reset(seed=3)
    flags = [env.step(np.array([0.1, 0.3], np.float32))[2:] for _ in range(15)]
    assert all(not t and not tr and "summary" not in i for t, tr, i in flags[:-1])
    terminated, truncated, info = flags[-1]
    assert truncated and not terminated
    summary = info["summary"]
    assert summary["stop_reason"] == "time_limit" and summary["seed"] == 3
    assert summary["sim_time_s"] == summary["time_limit_s"] == 1.5
    assert summary["coverage"] == round(info["coverage"], 4) and summary["distance_m"] > 0.0
    assert len(env.unwrapped.session.record.rows) == 16  # ticks 0..15, as at a time limit
    assert env.unwrapped.end_episode() == summary  # the ended episode's summary, again
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=3)
    assert "summary" not in env.step(np.zeros(2, np.float32))[4]


def test_time_limit_longer_than_registered_steps_warns(make_env):
    """A time_limit past 900 s under the registered max_episode_steps warns how to lift it;
    a matching max_episode_steps does not."""
    with pytest.warns(UserWarning, match="max_episode_steps=10000"):
        make_env(time_limit=1000.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = make_env(time_limit=1000.0, max_episode_steps=10000)
    assert env.spec.max_episode_steps == env.unwrapped.max_steps == 10000


def test_episode_summary_wrapper_by_hand():
    """EpisodeSummary outside a hand-made TimeLimit adds the summary; it refuses other envs;
    end_episode needs an episode."""
    from tb_explore.envs import ExploreEnv

    inner = ExploreEnv(world="practice")
    with pytest.raises(ResetNeeded):
        inner.end_episode()
    env = EpisodeSummary(TimeLimit(inner, 5))
    try:
        env.reset(seed=0)
        infos = [env.step(np.zeros(2, np.float32))[4] for _ in range(5)]
        assert "summary" not in infos[3]
        assert infos[4]["summary"]["sim_time_s"] == 0.5
    finally:
        env.close()
    with pytest.raises(TypeError, match="ExploreEnv"):
        EpisodeSummary(gym.make("CartPole-v1"))


def test_normalized_actions_scale_to_the_caps(make_env):
    """normalize_actions: Box(-1, 1, (2,), float32), which SB3's check accepts (the default
    box it would not); an action times (max_linear, max_angular) is the physical action:
    the same observations, rewards and commands as the default env given the scaled one."""
    plain = make_env(time_limit=10.0)
    unit = make_env(time_limit=10.0, normalize_actions=True)
    space = unit.action_space
    assert space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert not sb3_would_warn(space) and sb3_would_warn(plain.action_space)
    assert np.array_equal(unit.unwrapped.action_scale, [0.25, math.pi / 6])
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1.0, 1.0, (40, 2))
    actions[0] = (1.0, -1.0)
    actions[1] = (2.0, 0.0)  # beyond the box: twice the cap, which the governor caps
    unit.reset(seed=0)
    plain.reset(seed=0)
    for a in actions:
        out_u = unit.step(a.astype(np.float32))
        out_p = plain.step(a.astype(np.float32).astype(np.float64) * [0.25, math.pi / 6])
        assert same_observations([out_u[0]], [out_p[0]]) and out_u[1:] == out_p[1:]
        assert abs(out_u[4]["cmd_v"]) <= 0.25
    assert out_u[4]["distance"] > 0.05
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", ResourceWarning)
        check_env(make_env(time_limit=5.0, normalize_actions=True).unwrapped)
    with pytest.raises(ValueError, match="fractions of the caps"):
        unit.step([np.inf, 0.0])


@pytest.mark.slow
def test_default_episode_ends_at_step_9000_with_summary(make_env):
    """gym.make with no limits: a whole 900 s episode (about 25 s of CPU), truncated on step
    9,000 by the env and TimeLimit together, with the summary."""
    env = make_env()
    env.reset(seed=0)
    action = np.zeros(2, np.float32)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(action)
        steps += 1
    assert steps == 9000 and truncated and not terminated
    assert info["summary"]["stop_reason"] == "time_limit"
    assert info["summary"]["sim_time_s"] == info["summary"]["time_limit_s"] == 900.0
