"""Train a Stable-Baselines3 DQN as a copilot on the paper's assisted lander, then let it share
control with the simulated pilot, at several tolerances alpha.

The assisted environment is the paper's copilot MDP with a laggy pilot inside: the observation
is [state; one-hot of the pilot's action], the action is the executed one, the reward is the
general and feedback parts, and ``info["pilot_action"]`` is what the pilot asks for. The DQN
learns from its own actions (SB3 does not share control while it trains, unlike the Rust
copilot, which trains on the shared actions); ``shared_autonomy.sb3.SharedControl`` shares its
Q values with the pilot's action at deployment, as the Rust copilot does (equation 3, or the
authors' cascade with ``--rule cascade``). Alpha 1 is the pilot alone, alpha 0 the DQN alone.

    pip install ./python stable-baselines3
    python python/examples/sb3_shared_control.py --steps 200000 --episodes 100
"""

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN

import shared_autonomy  # noqa: F401  (registers the ids)
from shared_autonomy.sb3 import SharedControl, make_vec_env

ID = "shared_autonomy/AssistedLunarLander-v0"


def fly(policy, episodes, seed):
    """Success and crash rates of ``policy(obs, pilot_action) -> action`` over seeded
    episodes of the assisted lander."""
    env = gym.make(ID)
    outcomes = []
    obs, info = env.reset(seed=seed)
    while len(outcomes) < episodes:
        obs, _, term, trunc, info = env.step(policy(obs, info["pilot_action"]))
        if term or trunc:
            outcomes.append(info["outcome"])
            obs, info = env.reset()
    return outcomes.count("success") / episodes, outcomes.count("crash") / episodes


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=200_000, help="DQN training steps")
    p.add_argument("--envs", type=int, default=8, help="scenes stepped together in training")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes per alpha")
    p.add_argument("--rule", choices=["equation3", "cascade"], default="equation3")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    env = make_vec_env(ID, args.envs)
    model = DQN("MlpPolicy", env, learning_rate=1e-4, buffer_size=50_000,
                exploration_fraction=0.25, seed=args.seed, verbose=0, device="cpu")
    model.learn(total_timesteps=args.steps, progress_bar=False)

    print(f"| alpha | success | crash |   ({args.episodes} episodes each, seed {args.seed + 1})")
    print("|---|---|---|")
    for alpha in (1.0, 0.8, 0.6, 0.4, 0.0):
        share = SharedControl(model, alpha, env.unwrapped.scene_name, rule=args.rule)
        success, crash = fly(share.predict, args.episodes, args.seed + 1)
        print(f"| {alpha:.1f} | {success:.2f} | {crash:.2f} |")


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
