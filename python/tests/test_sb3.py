"""Stable-Baselines3 over the package (``shared_autonomy.sb3``). SB3 pulls PyTorch, which the
test command's environment does not install: these tests are marked slow and skip without
SB3. ``scripts/test-sb3.sh`` makes an environment with SB3 and runs them."""

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402
from stable_baselines3 import DQN, PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import shared_autonomy  # noqa: E402,F401
from shared_autonomy.sb3 import SB3VecEnv, SharedControl, make_vec_env  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("env_id, kwargs", [
    ("shared_autonomy/LunarLander-v0", {}),
    ("shared_autonomy/LunarLander-v0", {"continuous": True}),
    ("shared_autonomy/AssistedLunarLander-v0", {}),
    ("shared_autonomy/Quadrotor-v0", {}),
])
def test_the_adapter_steps_as_sb3s_dummy_vec_env_through_autoresets(env_id, kwargs):
    n, steps = 4, 1500
    ours = SB3VecEnv(env_id, n, **kwargs)
    theirs = DummyVecEnv([lambda: gym.make(env_id, **kwargs)] * n)
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    for v in (ours, theirs):
        v.seed(40)
    np.testing.assert_array_equal(ours.reset(), theirs.reset())
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(steps):
        if kwargs.get("continuous"):
            actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        else:
            actions = rng.integers(0, ours.action_space.n, n)
        a, b = ours.step(actions), theirs.step(actions)
        for x, y in zip(a[:3], b[:3]):
            np.testing.assert_array_equal(x, y)
        for ia, ib in zip(a[3], b[3]):
            assert ia["TimeLimit.truncated"] == ib["TimeLimit.truncated"]
            assert ia.get("outcome") == ib.get("outcome")
            assert ia.get("pilot_action") == ib.get("pilot_action")
            if "terminal_observation" in ib:
                ended += 1
                np.testing.assert_array_equal(ia["terminal_observation"],
                                              ib["terminal_observation"])
            else:
                assert "terminal_observation" not in ia
        for ra, rb in zip(ours.reset_infos, theirs.reset_infos):
            assert ra.get("pilot_action") == rb.get("pilot_action")
    assert ended > 0, "no episode ended: the autoreset went untested"


def test_ppo_learns_on_the_adapter_and_logs_episodes():
    env = make_vec_env("shared_autonomy/LunarLander-v0", 8)
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=256, n_epochs=2, seed=0, verbose=0,
                device="cpu")
    model.learn(total_timesteps=4096)
    assert model.num_timesteps >= 4096
    # VecMonitor saw whole episodes through the adapter's autoresets.
    assert len(model.ep_info_buffer) > 0
    assert all(np.isfinite(e["r"]) and e["l"] > 0 for e in model.ep_info_buffer)
    obs = env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (8,)


def test_shared_control_gives_the_pilots_action_at_alpha_one_and_the_dqns_at_zero():
    env = gym.make("shared_autonomy/AssistedLunarLander-v0")
    model = DQN("MlpPolicy", env, learning_starts=200, seed=1, verbose=0, device="cpu")
    model.learn(total_timesteps=1000)
    obs, info = env.reset(seed=3)
    batch, pilots = [], []
    for _ in range(60):
        batch.append(obs)
        pilots.append(info["pilot_action"])
        obs, _, term, trunc, info = env.step(info["pilot_action"])
        if term or trunc:
            obs, info = env.reset()
    batch, pilots = np.array(batch), np.array(pilots)
    scene = env.unwrapped.scene_name
    assert (SharedControl(model, 1.0, scene).predict(batch, pilots) == pilots).all()
    greedy, _ = model.predict(batch, deterministic=True)
    np.testing.assert_array_equal(SharedControl(model, 0.0, scene).predict(batch, pilots), greedy)
    one = SharedControl(model, 0.5, scene, rule="cascade").predict(batch[0], pilots[0])
    assert isinstance(one, int) and 0 <= one < 6
    with pytest.raises(ValueError):
        SharedControl(model, 1.5, scene)
