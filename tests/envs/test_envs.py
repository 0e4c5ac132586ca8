"""The Gymnasium environments: the API contract (env_checker), reproducible resets, the
episode's ends (collision, arrival, the time limit), the reward's terms, vectorised runs, and a
learning signal in the ``params`` mode (a seeded cross-entropy search beats the defaults)."""

import math

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import ddmpc.envs  # noqa: E402, F401  (registers the environments)
from ddmpc.envs import DEFAULT_PARAMS, BarnEnv, TrackEnv  # noqa: E402
from ddmpc.envs import worlds as env_worlds  # noqa: E402
from ddmpc.envs.barn import PARAMS_HIGH, PARAMS_LOW  # noqa: E402
from tests.conftest import BARN_FILE  # noqa: E402


def _episode(env, action, seed=0, max_steps=10_000):
    """Run ``action`` (an array, or a callable of the step) to the end; returns the return, the
    last info, the number of steps and whether it ended terminated."""
    env.reset(seed=seed)
    total = 0.0
    for k in range(max_steps):
        a = action(k) if callable(action) else action
        _, r, terminated, truncated, info = env.step(a)
        total += r
        if terminated or truncated:
            return total, info, k + 1, terminated
    raise AssertionError("episode did not end")


# --- the contract --------------------------------------------------------------------------
#: the actions are in the robot's units (m/s, rad/s, weights), not normalised: the checker's advice
_UNITS = pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")


@_UNITS
@pytest.mark.parametrize("mode", ["cmd", pytest.param("params", marks=pytest.mark.slow)])
def test_barn_env_passes_the_env_checker(mode):
    env = gymnasium.make("ddmpc/BARN-v0", world="small", plant="kinematic", action_mode=mode)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space["scan"].shape == (720,)
    assert env.observation_space["scan"].high.max() == pytest.approx(10.0)


@_UNITS
@pytest.mark.parametrize("scenario", ["sine", "circle", "figure8", "tutorial"])
@pytest.mark.parametrize("mode", ["wheels", "weights"])
def test_track_env_passes_the_env_checker(scenario, mode):
    env = gymnasium.make("ddmpc/Track-v0", scenario=scenario, action_mode=mode)
    check_env(env.unwrapped, skip_render_check=True)


def test_barn_observation_is_the_scan_the_goal_in_the_robot_frame_and_the_velocity():
    env = BarnEnv(world="small", action_mode="cmd")
    obs, info = env.reset(seed=0)
    assert obs["scan"].dtype == np.float32 and obs["scan"].shape == (720,)
    assert 0.0 <= obs["scan"].min() and obs["scan"].max() <= 10.0
    # the goal 6 m straight ahead of the start (facing +y); the block 2.5 m ahead in the middle beam
    np.testing.assert_allclose(obs["goal"], [6.0, 0.0], atol=1e-5)
    assert 2.0 < obs["scan"][360] < 2.5
    np.testing.assert_array_equal(obs["velocity"], [0.0, 0.0])
    obs, *_ = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert obs["velocity"][0] > 0.0 and abs(obs["velocity"][1]) < 1e-6
    assert obs["goal"][0] < 6.0
    assert obs in env.observation_space


# --- reproducibility ---------------------------------------------------------------------------
def _trajectory(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        out.append((obs, r, info["pose"]))
        if terminated or truncated:
            break
    return out


def _assert_same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        x, y = (x, ()) if isinstance(x, dict) else (x[0], x[1:]), (y, ()) if isinstance(y, dict) else (y[0], y[1:])
        for key in x[0]:
            np.testing.assert_array_equal(x[0][key], y[0][key])
        for u, v in zip(x[1], y[1]):
            np.testing.assert_array_equal(u, v)


def test_barn_reset_with_a_seed_is_reproducible_and_the_seed_matters():
    env = BarnEnv(world=["small", "small-open"], action_mode="cmd")
    rng = np.random.default_rng(7)
    actions = [env.action_space.low + rng.random(2) * (env.action_space.high - env.action_space.low) for _ in range(15)]
    first = _trajectory(env, 3, actions)
    again = _trajectory(env, 3, actions)
    _assert_same(first, again)
    # another seed: another draw of the laser's noise (1 cm), so another scan
    other, _ = env.reset(seed=4)
    assert not np.array_equal(other["scan"], first[0]["scan"])
    # the world is drawn from the set with the reset's generator: both are drawn over a few seeds
    drawn = set()
    for s in range(8):
        env.reset(seed=s)
        drawn.add(env.world.grid.occupied.sum())
    assert len(drawn) == 2


@pytest.mark.slow
def test_barn_params_mode_reset_with_a_seed_is_reproducible():
    env = BarnEnv(world="small", action_mode="params")
    actions = [np.array([2.0, 1.5, 0.05], np.float32), DEFAULT_PARAMS, np.array([0.5, 1.0, 0.1], np.float32)]
    _assert_same(_trajectory(env, 11, actions), _trajectory(env, 11, actions))


def test_track_reset_with_a_seed_is_reproducible():
    env = TrackEnv(scenario="sine", action_mode="wheels", plant=None)
    rng = np.random.default_rng(1)
    actions = [rng.uniform(-0.2, 0.2, 2).astype(np.float32) for _ in range(20)]
    obs0, _ = env.reset(seed=5)
    rewards0 = [env.step(a)[1] for a in actions]
    obs1, _ = env.reset(seed=5)
    rewards1 = [env.step(a)[1] for a in actions]
    np.testing.assert_array_equal(obs0["error"], obs1["error"])
    assert rewards0 == rewards1


# --- the episode's ends and the reward -----------------------------------------------------------
def test_driving_straight_into_the_block_is_a_collision_that_terminates():
    env = BarnEnv(world="small", action_mode="cmd")
    total, info, steps, terminated = _episode(env, np.array([1.5, 0.0], np.float32))
    assert terminated and info["collision"] and not info["success"]
    assert info["reward_terms"]["collision"] == -env.config.rewards.collision_penalty
    # the block's face is 2.5 - 0.075 m ahead and the Jackal's nose 0.254 m ahead of its centre
    assert 2.0 < info["pose"][1] < 2.25
    assert steps < 60


def test_driving_straight_down_the_open_corridor_arrives_within_the_goal_tolerance():
    env = BarnEnv(world="small-open", action_mode="cmd")
    total, info, steps, terminated = _episode(env, np.array([1.5, 0.0], np.float32))
    assert terminated and info["success"] and not info["collision"]
    # BARN's rule: within 1 m of the goal (6 m ahead); the step that crossed 1 m ended it
    assert 0.9 < info["distance_to_goal_m"] <= 1.0
    assert info["reward_terms"]["success"] == env.config.rewards.success_bonus
    # the terms add up: about 5 m of progress, the bonus, minus the time taken
    r = env.config.rewards
    expected = r.progress_per_m * (6.0 - info["distance_to_goal_m"]) + r.success_bonus - r.time_penalty_per_s * info["time_s"]
    assert total == pytest.approx(expected, abs=1e-9)


def test_standing_still_is_truncated_at_the_time_limit():
    env = BarnEnv(world="small", action_mode="cmd", time_limit_s=0.5)
    total, info, steps, terminated = _episode(env, np.zeros(2, np.float32))
    assert not terminated and steps == 10 and info["time_s"] == pytest.approx(0.5)
    assert total == pytest.approx(-0.5)


def test_each_reward_term_is_in_the_info_and_they_sum_to_the_reward():
    env = BarnEnv(world="small", action_mode="cmd")
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.array([1.0, 0.0], np.float32))
    assert set(info["reward_terms"]) == {"progress", "time", "collision", "success"}
    assert r == pytest.approx(sum(info["reward_terms"].values()))
    assert info["reward_terms"]["progress"] > 0.0 and info["reward_terms"]["time"] == pytest.approx(-0.05)


@pytest.mark.slow
@pytest.mark.parametrize("sensing", ["none", "lidar"])
def test_params_mode_with_the_default_parameters_reaches_the_goal_round_the_block(sensing):
    # 'none': the Navigator knows the map; 'lidar': it sees the block with the laser (the module:id form of make)
    env = gymnasium.make("ddmpc.envs:ddmpc/BARN-v0", world="small", action_mode="params", sensing=sensing)
    total, info, steps, terminated = _episode(env, DEFAULT_PARAMS)
    assert terminated and info["success"] and not info["collision"]
    assert total > 15.0


def test_track_rewards_minus_the_error_and_the_effort():
    env = TrackEnv(scenario="tutorial", action_mode="weights")
    total_mpc, info, steps, _ = _episode(env, env.default_action())
    assert set(info["reward_terms"]) == {"tracking", "effort"}
    assert info["position_error_m"] < 0.05
    # standing still: the reference runs away (1 m/s) until the error ends the episode
    still = TrackEnv(scenario="tutorial", action_mode="wheels")
    total_still, info, steps_still, terminated = _episode(still, np.zeros(2, np.float32))
    assert terminated and info["diverged"] and info["reward_terms"]["effort"] == 0.0
    assert total_still / steps_still < total_mpc / steps


@pytest.mark.parametrize("kwargs, field", [({"action_mode": "drive"}, "action_mode"), ({"plant": "gazebo"}, "plant"),
                                           ({"sensing": "sonar"}, "sensing"), ({"hold_ticks": 0}, "hold_ticks"),
                                           ({"world": "large"}, "world")])
def test_a_bad_setting_is_refused_naming_it(kwargs, field):
    with pytest.raises(ValueError, match=field):
        BarnEnv(**kwargs)
    with pytest.raises(ValueError, match="action_mode"):
        TrackEnv(action_mode="cmd")


# --- worlds ---------------------------------------------------------------------------------------
def test_without_the_barn_file_a_world_index_names_the_missing_file(monkeypatch):
    monkeypatch.setattr(env_worlds, "default_barn_file", lambda: None)
    with pytest.raises(FileNotFoundError, match="shared/datasets/barn/barn_0-149.json"):
        BarnEnv(world=3)
    with pytest.raises(FileNotFoundError, match="nowhere.json"):
        BarnEnv(world=3, barn_file="/nowhere.json")
    # no world named: the built-in small one
    env = BarnEnv()
    env.reset(seed=0)
    assert env.world.index == -1


@pytest.mark.skipif(BARN_FILE is None, reason="../shared/datasets/barn not present")
def test_barn_worlds_are_drawn_from_the_set_by_the_seed():
    env = BarnEnv(world=[0, 57, 123], action_mode="cmd")
    seen = set()
    for s in range(12):
        obs, info = env.reset(seed=s)
        seen.add(info["world"])
        assert obs in env.observation_space
    assert seen == {0, 57, 123}
    env.reset(seed=0, options={"world": 1})
    assert env.world_index == 57


# --- vectorised, physics --------------------------------------------------------------------------
@pytest.mark.slow
def test_an_async_vector_env_of_two_steps():
    envs = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make("ddmpc/BARN-v0", world="small", action_mode="cmd")
                                            for _ in range(2)])
    try:
        obs, info = envs.reset(seed=[0, 1])
        assert obs["scan"].shape == (2, 720)
        for _ in range(5):
            obs, r, terminated, truncated, info = envs.step(np.tile([1.0, 0.0], (2, 1)).astype(np.float32))
        assert r.shape == (2,) and np.all(r > -1.0)
        assert np.all(obs["goal"][:, 0] < 6.0)
    finally:
        envs.close()


@pytest.mark.slow
@_UNITS
def test_the_mujoco_plant_steps():
    pytest.importorskip("mujoco")
    env = BarnEnv(world="small", plant="mujoco", action_mode="cmd")
    check_env(env, skip_render_check=True)
    total, info, steps, terminated = _episode(env, np.array([1.5, 0.0], np.float32))
    assert terminated and info["collision"]      # a contact with the block


# --- a learning signal ------------------------------------------------------------------------------
def _cross_entropy(env, seed, iterations=3, population=6, elites=2):
    """A seeded cross-entropy search over one ``params`` action held through the episode, in
    the box's normalised coordinates, starting from the defaults; returns the best return."""
    rng = np.random.default_rng(seed)
    lo, hi = PARAMS_LOW.astype(float), PARAMS_HIGH.astype(float)
    mean, std = (DEFAULT_PARAMS - lo) / (hi - lo), np.full(3, 0.25)
    best = -math.inf
    for _ in range(iterations):
        xs = np.clip(rng.normal(mean, std, (population, 3)), 0.0, 1.0)
        returns = np.array([_episode(env, (lo + x * (hi - lo)).astype(np.float32))[0] for x in xs])
        top = xs[np.argsort(returns)[-elites:]]
        mean, std = top.mean(axis=0), np.maximum(top.std(axis=0), 0.05)
        best = max(best, float(returns.max()))
    return best


@pytest.mark.slow
def test_a_seeded_cross_entropy_search_over_params_beats_the_defaults():
    """On the built-in world the stack's defaults are already good (17.65: success in 7.4 s), so
    the search has little room: what it must find is a strictly better return, which needs the
    params to act on the drive (the weights, the speed limit, the margin)."""
    env = BarnEnv(world="small", action_mode="params")
    default, info, _, _ = _episode(env, DEFAULT_PARAMS)
    assert info["success"]
    best = _cross_entropy(env, seed=0)
    assert best > default + 1e-6


@pytest.mark.slow
@pytest.mark.skipif(env_worlds.default_dynabarn_file() is None, reason="../shared/datasets/dynabarn not present")
def test_a_dynabarn_world_is_an_episode_with_its_movers_tracked_and_judged():
    """world=320 (a DynaBARN index) reads the DynaBARN file beside the project; the params mode
    drives the stack with the movers tracked (DynaBARN's set-up) and the episode ends on arrival
    without contact; a mover is part of the laser's world and of the collision check."""
    env = BarnEnv(world=320, action_mode="params")
    ret, info, _, _ = _episode(env, DEFAULT_PARAMS)
    assert info["success"] and not info["collision"]
    assert env._nav.perceiver.tracker is not None and env._nav.perceiver.tracker.movers()
    assert env._laser_world.moving and env._collision.movers is not None
    check_env(BarnEnv(world=320, action_mode="cmd"), skip_render_check=True)
