"""Copies of the environments (pickle, deep copy) continue bit for bit; per-environment
seeds for the vector env."""

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import shared_autonomy
from shared_autonomy import _core

pytestmark = pytest.mark.filterwarnings("ignore:.*maximum value is infinity")


def _play(env, rng, n):
    """`n` random steps, resetting unseeded at each end: everything observed, as data."""
    out = []
    for _ in range(n):
        obs, r, term, trunc, info = env.step(int(rng.integers(env.action_space.n)))
        out.append((obs.tobytes(), float(r), term, trunc, info["outcome"], info.get("pilot_action")))
        if term or trunc:
            obs, info = env.reset()
            out.append((obs.tobytes(), int(info["seed"])))
    return out


@pytest.mark.parametrize("env_id", sorted(shared_autonomy.IDS))
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copy_continues_bit_for_bit_through_later_episodes(env_id, how):
    env = gym.make(env_id)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    _play(env, rng, 150)
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    state = rng.bit_generator.state
    ours = _play(env, rng, 1500)
    rng.bit_generator.state = state
    assert _play(twin, rng, 1500) == ours
    assert sum(1 for x in ours if len(x) == 2) >= 1, "the copies went through an unseeded reset"


def test_a_fresh_environment_pickles_and_a_foreign_state_is_refused():
    env = gym.make("shared_autonomy/LunarLander-v0")
    twin = pickle.loads(pickle.dumps(env))
    a, _ = env.reset(seed=2)
    b, _ = twin.reset(seed=2)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="not a saved environment state"):
        _core._restore_env(("gym-lander", None, "raw", 3.0, "{}"), "nonsense")
    # Six-action steps replayed on Gymnasium's four-action lander.
    foreign = '{"seeds": null, "episode": [1, [5, 5]]}'
    with pytest.raises(ValueError, match="other arguments"):
        _core._restore_env(("gym-lander", None, "raw", 3.0, "{}"), foreign)


def test_the_vector_env_pickles_with_its_pending_autoresets():
    vec = gym.make_vec("shared_autonomy/AssistedLunarLander-v0", num_envs=4,
                       vectorization_mode="vector_entry_point")
    vec.reset(seed=7)
    rng = np.random.default_rng(3)
    for _ in range(400):
        _, _, term, trunc, _ = vec.step(rng.integers(0, 6, size=4))
        if (term | trunc).any():
            break
    assert (term | trunc).any(), "an autoreset is due"
    twin = pickle.loads(pickle.dumps(vec))
    for _ in range(800):
        actions = rng.integers(0, 6, size=4)
        a, b = vec.step(actions), twin.step(actions)
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a[4]["pilot_action"], b[4]["pilot_action"])


def test_the_vector_env_takes_one_seed_per_environment():
    vec = shared_autonomy.SharedAutonomyVectorEnv(3, scene="lander")
    obs, _ = vec.reset(seed=[11, 4, 11])
    lone = shared_autonomy.SharedAutonomyEnv(scene="lander")
    np.testing.assert_array_equal(obs[0], lone.reset(seed=11)[0])
    np.testing.assert_array_equal(obs[1], lone.reset(seed=4)[0])
    np.testing.assert_array_equal(obs[0], obs[2])
    # None: the next of that environment's own stream, as a lone reset() draws it.
    obs, _ = vec.reset(seed=[None, 4, None])
    lone.reset(seed=11)
    np.testing.assert_array_equal(obs[0], lone.reset()[0])
    np.testing.assert_array_equal(obs[1], shared_autonomy.SharedAutonomyEnv(scene="lander").reset(seed=4)[0])
    with pytest.raises(ValueError, match="2 seeds for 3 environments"):
        vec.reset(seed=[1, 2])
    fresh = shared_autonomy.SharedAutonomyVectorEnv(2, scene="lander")
    a, _ = fresh.reset(seed=[None, None])
    assert not np.array_equal(a[0], a[1])


def test_the_final_steps_info_has_the_pilots_action_too():
    env = gym.make("shared_autonomy/AssistedLunarLander-v0")
    env.reset(seed=4)
    while True:
        _, _, term, trunc, info = env.step(1)
        assert 0 <= info["pilot_action"] < 6
        if term or trunc:
            break
    bare = gym.make("shared_autonomy/LunarLander-v0")
    bare.reset(seed=4)
    assert "pilot_action" not in bare.step(0)[4], "a bare scene has no pilot"


def test_the_vector_envs_infos_follow_gymnasiums_masks():
    vec = shared_autonomy.SharedAutonomyVectorEnv(4, scene="lander", pilot="laggy")
    _, info = vec.reset(seed=0)
    assert info["_pilot_action"].all() and (info["pilot_action"] >= 0).all()
    rng = np.random.default_rng(0)
    for _ in range(1000):
        _, _, term, trunc, info = vec.step(rng.integers(0, 6, size=4))
        ended = term | trunc
        # Every environment's info has an outcome (None while it runs), as in Gymnasium's.
        assert info["_outcome"].all()
        assert info["outcome"].dtype == object
        assert all(isinstance(o, str) for o in info["outcome"][ended])
        assert all(o is None for o in info["outcome"][~ended])
        # The final state's too: every step reports the pilot's action.
        assert info["_pilot_action"].all() and (info["pilot_action"] >= 0).all()
        for key in ("reward_general", "reward_feedback", "reward_goal_shaping", "reset"):
            assert info[f"_{key}"].all() and info[key].shape == (4,)
        if ended.any():
            return
    pytest.fail("no episode ended in 1000 steps")


def test_rendering_headless_leaves_stderr_quiet(tmp_path):
    # A fresh interpreter without a runtime directory, as on a headless machine.
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("XDG_RUNTIME_DIR", "NODEVICE_SELECT")}
    code = ("import gymnasium as gym, shared_autonomy\n"
            "e = gym.make('shared_autonomy/LunarLander-v0', render_mode='rgb_array')\n"
            "e.reset(seed=1)\n"
            "assert e.render().shape == (400, 600, 3)\n")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    if r.returncode != 0 and "no graphics adapter" in r.stderr and not os.environ.get("SA_REQUIRE_RENDER"):
        pytest.skip("no graphics adapter here")
    assert r.returncode == 0, r.stderr
    assert r.stderr == "", r.stderr


@pytest.mark.parametrize("env_id", ["shared_autonomy/LunarLanderPaper-v0", "shared_autonomy/AssistedQuadrotor-v0"])
def test_same_step_autoreset_matches_gymnasiums_sync_vector_env(env_id):
    n = 3
    ours = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    assert ours.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    theirs = gym.vector.SyncVectorEnv([lambda: gym.make(env_id) for _ in range(n)],
                                      autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    a, _ = ours.reset(seed=12)
    b, _ = theirs.reset(seed=12)
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(5)
    ended = 0
    for _ in range(700):
        actions = rng.integers(0, ours.single_action_space.n, size=n)
        o1, r1, t1, u1, i1 = ours.step(actions)
        o2, r2, t2, u2, i2 = theirs.step(actions)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2.astype(np.float32))
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(u1, u2)
        done = t1 | u1
        # final_obs and final_info only on a step where an episode ended, as in Gymnasium's.
        assert ("final_obs" in i1) == ("final_obs" in i2) == done.any()
        if not done.any():
            continue
        np.testing.assert_array_equal(i1["_final_obs"], done)
        for k in np.flatnonzero(done):
            np.testing.assert_array_equal(i1["final_obs"][k], i2["final_obs"][k])
            # The ended step's infos in final_info, the new episode's at the top.
            for key in ("outcome", "reward_feedback", "pilot_action"):
                mine, gyms = i1["final_info"], i2["final_info"]
                absent = np.zeros(n, bool)
                assert mine.get(f"_{key}", absent)[k] == gyms.get(f"_{key}", absent)[k], key
                if gyms.get(f"_{key}", absent)[k]:
                    assert mine[key][k] == gyms[key][k], key
            # A bare scene has no pilot_action key at all, as in Gymnasium's.
            assert i1.get("_pilot_action", absent)[k] == i2.get("_pilot_action", absent)[k]
            if "pilot_action" in i2:
                assert i1["pilot_action"][k] == i2["pilot_action"][k]
            ended += 1
    assert ended > 0
    theirs.close()


def test_gymnasiums_vector_wrappers_wrap_the_vector_env():
    # The documented way to use wrappers: wrap the vector env make_vec returns.
    vec = gym.wrappers.vector.RecordEpisodeStatistics(
        gym.make_vec("shared_autonomy/LunarLander-v0", num_envs=4, vectorization_mode="vector_entry_point"))
    vec.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(1500):
        _, _, term, trunc, info = vec.step(rng.integers(0, 4, size=4))
        if "episode" in info:
            done = info["_episode"]
            assert done.any() and (info["episode"]["l"][done] > 0).all()
            return
    pytest.fail("no episode statistics in 1500 steps")
