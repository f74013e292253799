"""Gymnasium's options on the core: the continuous lander (``continuous=True``), ``gravity``,
and ``reset(options=...)`` (the assisted environments' pilot and decoder)."""

import copy
import os
import pickle
import struct

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import InvalidAction
from gymnasium.utils.env_checker import check_env

import shared_autonomy
from shared_autonomy import _core
from test_envs import Fnv1a, heuristic_episode

CONTINUOUS_IDS = ["shared_autonomy/LunarLander-v0", "shared_autonomy/LunarLanderPaper-v0"]


def test_the_continuous_golden_hash_comes_out_through_gymnasiums_api():
    """What `golden::continuous_landers` hashes (the paper's task, then Gymnasium's under
    gravity -6.5, one throttle stream), played through `gymnasium.make`."""
    h = Fnv1a()
    throttles = iter(_core.golden_throttles(6 * 1000))
    for env_id, kwargs, seed in [
        ("shared_autonomy/LunarLanderPaper-v0", {}, 21),
        ("shared_autonomy/LunarLander-v0", {"gravity": -6.5}, 31),
    ]:
        env = gym.make(env_id, continuous=True, **kwargs)
        for ep in range(3):
            obs, info = env.reset(seed=seed + ep)
            h.f32s(obs)
            h.f32s(info["goal"])
            steps = 0
            while True:
                obs, _, term, trunc, info = env.step(np.array(next(throttles), np.float32))
                steps += 1
                h.f32s(obs)
                h.f32s([info["reward_general"], info["reward_feedback"],
                        info["reward_goal_shaping"]])
                if term or trunc:
                    h.bytes(info["outcome"].encode())
                    break
            h.bytes(struct.pack("<I", steps))
    assert h.h == _core.GOLDEN["CONTINUOUS_LANDERS"]


@pytest.mark.parametrize("env_id", CONTINUOUS_IDS)
def test_check_env_passes_for_the_continuous_landers(env_id):
    env = gym.make(env_id, continuous=True, gravity=-8.0)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert env.unwrapped.continuous
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("gravity", [-10.0, -7.0])
def test_gymnasiums_heuristic_flies_our_continuous_lander_as_it_flies_gymnasiums(gravity):
    """Gymnasium's own controller, which reads ``env.continuous`` and answers with throttles,
    on its LunarLander-v3 and on ours, over the same 30 seeds (seeds 5000 on: the settings
    were looked at on others)."""

    def returns(env_id):
        env = gym.make(env_id, continuous=True, gravity=gravity)
        return np.array([heuristic_episode(env, seed)[0] for seed in range(5000, 5030)])

    ours, theirs = returns("shared_autonomy/LunarLander-v0"), returns("LunarLander-v3")
    assert (ours > 200).mean() >= 0.9 and (theirs > 200).mean() >= 0.9, (ours, theirs)
    assert abs(ours.mean() - theirs.mean()) < 10.0, (ours.mean(), theirs.mean())


def test_a_bad_throttle_is_invalid_action_and_changes_nothing():
    env = gym.make("shared_autonomy/LunarLander-v0", continuous=True).unwrapped
    env.reset(seed=2)
    *_, info = env.step(np.array([0.9, 0.0], np.float32))
    for bad in ([np.nan, 0.0], [0.0, np.inf], [1.0], [[1.0, 0.0]], "up", 2):
        with pytest.raises(InvalidAction):
            env.step(bad)
    *_, after = env.step([0.9, 0.0])
    assert after["steps"] == info["steps"] + 1
    discrete = gym.make("shared_autonomy/LunarLander-v0").unwrapped
    discrete.reset(seed=2)
    with pytest.raises(InvalidAction):
        discrete.step(np.array([0.5, 0.5], np.float32))


@pytest.mark.parametrize("env_id, kwargs", [
    ("shared_autonomy/Quadrotor-v0", {"continuous": True}),
    ("shared_autonomy/AssistedLunarLander-v0", {"continuous": True}),
    ("shared_autonomy/Quadrotor-v0", {"gravity": -5.0}),
    ("shared_autonomy/LunarLander-v0", {"gravity": 0.0}),
    ("shared_autonomy/LunarLander-v0", {"gravity": -12.5}),
    ("shared_autonomy/LunarLander-v0", {"continous": True}),
])
def test_an_option_the_scene_has_not_got_is_refused_with_a_message(env_id, kwargs):
    with pytest.raises(ValueError) as e:
        gym.make(env_id, **kwargs)
    assert str(e.value)


def play(env, throttles):
    out = []
    for t in throttles:
        obs, r, term, trunc, info = env.step(t)
        out.append((obs.tobytes(), float(r), term, trunc))
        if term or trunc:
            env.reset()
    return out


def test_a_continuous_env_pickles_mid_episode_and_continues_bit_for_bit():
    rng = np.random.default_rng(7)
    env = gym.make("shared_autonomy/LunarLander-v0", continuous=True, gravity=-9.0).unwrapped
    env.reset(seed=12)
    play(env, rng.uniform(-1, 1, (40, 2)).astype(np.float32))
    rest = rng.uniform(-1, 1, (900, 2)).astype(np.float32)
    for clone in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        assert play(clone, rest) == play(copy.deepcopy(env), rest)
    assert play(pickle.loads(pickle.dumps(env)), rest) == play(env, rest)


def test_the_continuous_vector_env_matches_single_envs():
    n, steps = 3, 400
    rng = np.random.default_rng(3)
    throttles = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    vec = gym.make_vec("shared_autonomy/LunarLander-v0", n, vectorization_mode="vector_entry_point",
                       continuous=True)
    assert vec.action_space == gym.spaces.Box(-1.0, 1.0, (n, 2), np.float32)
    sync = gym.vector.SyncVectorEnv(
        [lambda: gym.make("shared_autonomy/LunarLander-v0", continuous=True)] * n)
    for v in (vec, sync):
        v.reset(seed=100)
    for t in range(steps):
        a = vec.step(throttles[t])
        b = sync.step(throttles[t])
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
    with pytest.raises(InvalidAction):
        vec.step(throttles[0][:2])
    sync.close()


def test_a_reset_option_switches_the_pilot_from_that_episode_and_keeps_the_seed_stream():
    env = gym.make("shared_autonomy/AssistedLunarLander-v0").unwrapped
    twin = gym.make("shared_autonomy/AssistedLunarLander-v0", pilot="none").unwrapped
    env.reset(seed=4)
    twin.reset(seed=4)
    # The no-op pilot asks for the no-op (1) everywhere; the laggy one does not.
    _, info = env.reset(options={"pilot": "none"})
    _, twin_info = twin.reset()
    assert info["seed"] == twin_info["seed"]
    for _ in range(30):
        *_, info = env.step(3)
        *_, twin_info = twin.step(3)
        assert info["pilot_action"] == twin_info["pilot_action"] == 1
    # A copy is built with the pilot switched to.
    assert play(pickle.loads(pickle.dumps(env)), [3] * 200) == play(twin, [3] * 200)


def test_a_reset_option_that_would_change_the_observation_is_refused_and_changes_nothing():
    env = gym.make("shared_autonomy/AssistedLunarLander-v0", decoder="lstm").unwrapped
    obs, _ = env.reset(seed=1, options={"decoder": "bayes", "pilot": "sensor"})
    assert obs.shape == env.observation_space.shape
    env.step(1)
    state = pickle.dumps(env)
    for bad in ({"decoder": "raw"}, {"pilot": "nobody"}, {"pilto": "noisy"}):
        with pytest.raises(ValueError):
            env.reset(options=bad)
    assert play(env, [1] * 100) == play(pickle.loads(state), [1] * 100)
    bare = gym.make("shared_autonomy/LunarLander-v0").unwrapped
    with pytest.raises(ValueError, match="bare scene"):
        bare.reset(seed=0, options={"pilot": "laggy"})
    bare.reset(seed=0, options={})


def test_the_vector_env_takes_the_same_reset_options():
    vec = gym.make_vec("shared_autonomy/AssistedLunarLander-v0", 3,
                       vectorization_mode="vector_entry_point")
    vec.reset(seed=9, options={"pilot": "none"})
    for _ in range(20):
        *_, infos = vec.step(np.full(3, 4))
        assert (infos["pilot_action"] == 1).all()
    with pytest.raises(ValueError):
        vec.reset(options={"decoder": "lstm"})
    *_, infos = vec.step(np.full(3, 4))
    assert (infos["pilot_action"] == 1).all()
    copied = pickle.loads(pickle.dumps(vec))
    copied.reset(seed=1)
    *_, infos = copied.step(np.full(3, 4))
    assert (infos["pilot_action"] == 1).all()


def test_the_vector_env_renders_one_frame_per_scene_as_the_single_env_draws_it():
    n = 3
    vec = gym.make_vec("shared_autonomy/LunarLanderPaper-v0", n,
                       vectorization_mode="vector_entry_point", render_mode="rgb_array",
                       render_size=(120, 80))
    assert gym.make_vec("shared_autonomy/LunarLanderPaper-v0", n,
                        vectorization_mode="vector_entry_point").render() is None
    vec.reset(seed=50)
    for _ in range(10):
        vec.step(np.full(n, 4))
    try:
        frames = vec.render()
    except RuntimeError as e:
        if os.environ.get("SA_REQUIRE_RENDER") == "1":
            raise
        pytest.skip(f"no graphics adapter here: {e}")
    assert len(frames) == n and all(f.shape == (80, 120, 3) for f in frames)
    for i in range(n):
        single = gym.make("shared_autonomy/LunarLanderPaper-v0", render_mode="rgb_array",
                          render_size=(120, 80))
        single.reset(seed=50 + i)
        for _ in range(10):
            single.step(4)
        np.testing.assert_array_equal(frames[i], single.render())
    assert not np.array_equal(frames[0], frames[1]), "each scene its own frame"
    with pytest.raises(ValueError):
        gym.make_vec("shared_autonomy/Quadrotor-v0", 2, vectorization_mode="vector_entry_point",
                     render_mode="human")


def test_a_time_limit_given_to_the_scene_ends_with_outcome_timeout():
    for env in (gym.make("shared_autonomy/LunarLander-v0", time_limit=30),
                shared_autonomy.SharedAutonomyEnv("gym-lander", max_episode_steps=30)):
        env.reset(seed=0)
        for t in range(30):
            *_, term, trunc, info = env.step(0)
        assert (term, trunc, info["outcome"]) == (False, True, "timeout")
    # make_vec hands max_episode_steps to the scenes themselves.
    vec = gym.make_vec("shared_autonomy/LunarLander-v0", 2, vectorization_mode="vector_entry_point",
                       max_episode_steps=30)
    vec.reset(seed=0)
    for _ in range(30):
        _, _, term, trunc, infos = vec.step(np.zeros(2, np.int64))
    assert trunc.all() and list(infos["outcome"]) == ["timeout", "timeout"]
    with pytest.raises(ValueError):
        shared_autonomy.SharedAutonomyEnv("gym-lander", time_limit=30, max_episode_steps=40)


def hover(s):
    """Gymnasium's LunarLander heuristic with its target raised off the ground: it holds the
    craft in the air, so only a time limit ends the episode."""
    angle_targ = np.clip(s[0] * 0.5 + s[2] * 1.0, -0.4, 0.4)
    hover_targ = 0.55 * abs(s[0]) + 0.5
    angle_todo = (angle_targ - s[4]) * 0.5 - s[5] * 1.0
    hover_todo = (hover_targ - s[1]) * 0.5 - s[3] * 0.5
    if hover_todo > abs(angle_todo) and hover_todo > 0.05:
        return 2
    if angle_todo < -0.05:
        return 3
    if angle_todo > 0.05:
        return 1
    return 0


def _fly(env, steps):
    obs, _ = env.reset(seed=0)
    for t in range(1, steps + 1):
        obs, _, term, trunc, info = env.step(hover(obs))
        if term or trunc:
            return t, term, trunc, info.get("outcome")
    return steps, False, False, None


def test_a_time_limit_longer_than_the_scenes_reaches_the_scene():
    # time_limit=1500 was cut at 1000 by the registered TimeLimit with no outcome:
    # Gymnasium's lander flies to the step it is given, and so does ours now, ending with
    # outcome "timeout". (max_episode_steps=1500 through gymnasium.make is Gymnasium's own
    # TimeLimit, which the scene cannot see: it still ends at the scene's 1000.)
    reference = _fly(gym.make("LunarLander-v3", max_episode_steps=1500), 2000)
    assert reference[:3] == (1500, False, True)
    env = gym.make("shared_autonomy/LunarLander-v0", time_limit=1500)
    assert env.unwrapped.max_episode_steps == 1500
    assert _fly(env, 2000) == (1500, False, True, "timeout")
    # Sync vector envs build theirs through gymnasium.make; ours hands it to the scenes.
    for mode, kwargs in (("sync", {"time_limit": 1500}), ("vector_entry_point", {"max_episode_steps": 1500})):
        vec = gym.make_vec("shared_autonomy/LunarLander-v0", 1, vectorization_mode=mode, **kwargs)
        obs, _ = vec.reset(seed=0)
        for t in range(1, 1501):
            obs, _, term, trunc, infos = vec.step(np.array([hover(obs[0])]))
            if term[0] or trunc[0]:
                break
        assert (t, bool(trunc[0]), infos["outcome"][0]) == (1500, True, "timeout"), mode
    # Without one, the scene's own limit ends the episode, with its outcome.
    assert _fly(gym.make("shared_autonomy/LunarLander-v0"), 2000) == (1000, False, True, "timeout")


def test_a_subclass_step_runs():
    # The base class bound the core's step on every instance, over a subclass's own.
    class Doubled(shared_autonomy.SharedAutonomyEnv):
        def step(self, action):
            obs, reward, term, trunc, info = super().step(action)
            return obs, 2 * reward, term, trunc, {**info, "doubled": True}

    plain = shared_autonomy.SharedAutonomyEnv("gym-lander")
    env = Doubled("gym-lander")
    plain.reset(seed=3)
    env.reset(seed=3)
    _, r0, *_ = plain.step(2)
    _, r1, _, _, info = env.step(2)
    assert info["doubled"] and r1 == 2 * r0


def test_a_misshaped_action_batch_is_refused_with_the_shape_it_expected():
    # (2, 2) and (2, 1) arrays were reshaped to (4,) and (2,), driving the wrong scenes.
    vec = gym.make_vec("shared_autonomy/LunarLander-v0", 2, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    for bad in (np.zeros((2, 2), np.int64), np.zeros((2, 1), np.int64), np.zeros(3, np.int64)):
        with pytest.raises(InvalidAction, match=r"expected \(2,\)"):
            vec.step(bad)
    vec.step(np.zeros(2, np.int64))


def test_any_seed_gymnasium_accepts_is_accepted_and_reproduces():
    # 2**64 raised a bare OverflowError where LunarLander-v3 takes 2**64 and 2**70.
    reference = gym.make("LunarLander-v3")
    env = gym.make("shared_autonomy/LunarLander-v0")
    for seed in (2**64, 2**70, 2**127 + 5):
        reference.reset(seed=seed)
        a, _ = env.reset(seed=seed)
        b, _ = env.reset(seed=seed)
        assert (a == b).all()
    # A negative seed in a list got OverflowError; it gets Gymnasium's own error, as its
    # environments give it.
    vec = gym.make_vec("shared_autonomy/LunarLander-v0", 2, vectorization_mode="vector_entry_point")
    with pytest.raises(gym.error.Error, match="Seed must be"):
        gym.make("LunarLander-v3").reset(seed=-1)
    with pytest.raises(gym.error.Error, match="Seed must be"):
        vec.reset(seed=[0, -1])
    with pytest.raises(gym.error.Error, match="Seed must be"):
        env.reset(seed=-1)
    big, _ = vec.reset(seed=[2**70, 3])
    again, _ = vec.reset(seed=[2**70, 3])
    assert (big == again).all()


def test_reset_options_that_are_not_a_dict_are_named():
    env = gym.make("shared_autonomy/AssistedLunarLander-v0")
    with pytest.raises(ValueError, match="must be a dict, not list"):
        env.reset(options=[("pilot", "noisy")])
