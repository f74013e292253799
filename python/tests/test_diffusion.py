"""The diffusion copilot from Python: the shipped model behind the ``diffusion`` and ``ida``
rules, deciding as the Rust copilot decides, refusing what it cannot take."""

import gymnasium as gym
import numpy as np
import pytest

import shared_autonomy
from shared_autonomy import DiffusionCopilot


def _fly(env, seed, choose):
    obs, info = env.reset(seed=seed)
    while True:
        action = choose(obs[:8], info["pilot_action"])
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            return info["outcome"]


def test_the_diffusion_copilot_lands_the_laggy_pilot_more_often_than_it_lands_alone():
    env = gym.make("shared_autonomy/AssistedLunarLander-v0", pilot="laggy")
    copilot = DiffusionCopilot("lander", preset="paper")
    assert copilot.rule == "diffusion" and copilot.gamma == pytest.approx(0.5)
    seeds = range(200, 212)
    alone = [_fly(env, s, lambda o, p: p) for s in seeds]
    helped = [_fly(env, s, copilot.act) for s in seeds]
    assert helped.count("success") > alone.count("success"), (alone, helped)
    assert helped.count("crash") < alone.count("crash"), (alone, helped)


def test_a_level_of_zero_keeps_the_pilot_and_the_same_input_the_same_action():
    zero = DiffusionCopilot(rule="diffusion", gamma=0.0)
    obs = np.array([0.1, 0.8, 0.0, -0.3, 0.05, 0.0, 0.0, 0.0], np.float32)
    assert [zero.act(obs, a) for a in range(6)] == list(range(6))
    ida = DiffusionCopilot(rule="ida")
    assert ida.rule == "ida" and 0 <= ida.act(obs, 3) < 6
    c = DiffusionCopilot(rule="diffusion-0.7")
    assert c.rule == "diffusion-0.700"
    assert [c.act(obs, 1) for _ in range(5)] == [c.act(obs, 1)] * 5


def test_the_continuous_lander_executes_the_denoised_throttle():
    env = gym.make("shared_autonomy/LunarLanderPaper-v0", continuous=True)
    copilot = DiffusionCopilot("lander")
    obs, _ = env.reset(seed=3)
    assert DiffusionCopilot(gamma=0.0).act_throttle(obs, [0.25, -0.5]) == [0.25, -0.5]
    steps = 0
    while True:
        main, lateral = copilot.act_throttle(obs, [-1.0, 0.0])
        assert -1.0 <= main <= 1.0 and -1.0 <= lateral <= 1.0
        obs, _, term, trunc, _ = env.step(np.array([main, lateral], np.float32))
        steps += 1
        if term or trunc:
            break
    assert steps > 1
    with pytest.raises(ValueError, match="discrete"):
        DiffusionCopilot(rule="ida").act_throttle(obs, [0.0, 0.0])
    with pytest.raises(ValueError, match="quadrotor"):
        DiffusionCopilot("quadrotor").act_throttle(np.zeros(10, np.float32), [0.0, 0.0])


def test_wrong_rules_levels_observations_and_actions_are_refused():
    with pytest.raises(ValueError, match="not a diffusion rule"):
        DiffusionCopilot(rule="equation3")
    with pytest.raises(ValueError, match="gamma"):
        DiffusionCopilot(gamma=1.5)
    with pytest.raises(ValueError, match="unknown sharing rule"):
        DiffusionCopilot(rule="difusion")
    c = DiffusionCopilot()
    with pytest.raises(ValueError, match="8 values"):
        c.act(np.zeros(14, np.float32), 0)
    with pytest.raises(ValueError, match="finite"):
        c.act(np.full(8, np.nan, np.float32), 0)
    with pytest.raises(gym.error.InvalidAction):
        c.act(np.zeros(8, np.float32), 6)
    assert "DiffusionCopilot" in shared_autonomy.__all__
