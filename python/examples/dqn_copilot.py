"""A copilot by DQN on the paper's assisted lander, in CleanRL's single-file style.

Everything is in this file: the arguments (one documented dataclass, every flag from it),
the Q-network, its optimiser, the replay buffer and the loop, so that a researcher can read
it top to bottom and change it. It needs only NumPy and this package (no deep-learning
framework: the network is a two-hidden-layer MLP with its gradients written out), so it runs
wherever the wheel installs; swap in PyTorch by replacing ``QNetwork`` and ``Adam``.

The environment is the package's vector env over ``shared_autonomy/AssistedLunarLander-v0``:
the observation is [state; one-hot of the simulated pilot's action], the action is the
executed one, the reward is the paper's general and feedback parts. **Gymnasium 1.x
autoreset** (``NEXT_STEP``, Gymnasium's default and this env's): the step after an episode
ends returns the next episode's first observation, with the action ignored and reward 0. That
step is no transition, so it is not stored (CleanRL's scripts for Gymnasium 0.29 read
``infos["final_observation"]`` instead, which Gymnasium 1.x no longer has, and stop at the
first truncation). At the end the greedy network shares control with the pilot through
``shared_autonomy.shared_action`` (the paper's equation 3) and its success rate is printed.

    python python/examples/dqn_copilot.py --total-timesteps 200000
    python python/examples/dqn_copilot.py --total-timesteps 3000 --learning-starts 500 --summary out.json

Results vary with the seed; this is a starting point, not the paper's copilot (for that,
``sa train-copilot``).
"""

import argparse
import dataclasses
import json
import time

import gymnasium as gym
import numpy as np

import shared_autonomy

ID = "shared_autonomy/AssistedLunarLander-v0"


@dataclasses.dataclass
class Args:
    seed: int = 1
    """seed of the environments, the network and the exploration"""
    num_envs: int = 4
    """environments stepped together"""
    total_timesteps: int = 200_000
    """environment steps over all environments"""
    learning_rate: float = 2.5e-4
    """Adam's step size"""
    buffer_size: int = 50_000
    """transitions the replay buffer holds"""
    gamma: float = 0.99
    """discount"""
    target_network_frequency: int = 500
    """steps between copies of the Q-network into the target network"""
    batch_size: int = 128
    """transitions per update"""
    start_e: float = 1.0
    """exploration epsilon at the start"""
    end_e: float = 0.05
    """exploration epsilon at the end of its schedule"""
    exploration_fraction: float = 0.5
    """share of total_timesteps over which epsilon falls"""
    learning_starts: int = 10_000
    """steps before the first update"""
    train_frequency: int = 10
    """steps between updates"""
    hidden: int = 64
    """units in each of the two hidden layers"""
    alpha: float = 0.6
    """the pilot's tolerance when the trained network shares control (equation 3)"""
    eval_episodes: int = 20
    """episodes flown with control sharing at the end"""
    summary: str = ""
    """a JSON file for the run's figures (none when empty)"""


def parse_args():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    for f in dataclasses.fields(Args):
        ap.add_argument(f"--{f.name.replace('_', '-')}", type=type(f.default), default=f.default)
    return Args(**vars(ap.parse_args()))


class QNetwork:
    """obs -> Q values: two ReLU layers, He-initialised."""

    def __init__(self, obs_dim, n_actions, hidden, rng):
        sizes = [obs_dim, hidden, hidden, n_actions]
        self.params = []
        for a, b in zip(sizes[:-1], sizes[1:]):
            self.params += [rng.normal(0, np.sqrt(2 / a), (a, b)).astype(np.float32),
                            np.zeros(b, np.float32)]

    def forward(self, x):
        w1, b1, w2, b2, w3, b3 = self.params
        h1 = np.maximum(x @ w1 + b1, 0)
        h2 = np.maximum(h1 @ w2 + b2, 0)
        return h2 @ w3 + b3, (x, h1, h2)

    def __call__(self, x):
        return self.forward(x)[0]

    def grads(self, cache, dq):
        """The parameters' gradients for dL/dq = ``dq``."""
        x, h1, h2 = cache
        _, _, w2, _, w3, _ = self.params
        dh2 = (dq @ w3.T) * (h2 > 0)
        dh1 = (dh2 @ w2.T) * (h1 > 0)
        return [x.T @ dh1, dh1.sum(0), h1.T @ dh2, dh2.sum(0), h2.T @ dq, dq.sum(0)]

    def copy_from(self, other):
        self.params = [p.copy() for p in other.params]


class Adam:
    def __init__(self, params, lr, b1=0.9, b2=0.999, eps=1e-8):
        self.lr, self.b1, self.b2, self.eps, self.t = lr, b1, b2, eps, 0
        self.m = [np.zeros_like(p) for p in params]
        self.v = [np.zeros_like(p) for p in params]

    def step(self, params, grads):
        self.t += 1
        for p, g, m, v in zip(params, grads, self.m, self.v):
            m *= self.b1
            m += (1 - self.b1) * g
            v *= self.b2
            v += (1 - self.b2) * g * g
            mh = m / (1 - self.b1**self.t)
            vh = v / (1 - self.b2**self.t)
            p -= self.lr * mh / (np.sqrt(vh) + self.eps)


class ReplayBuffer:
    def __init__(self, size, obs_dim, rng):
        self.obs = np.zeros((size, obs_dim), np.float32)
        self.next_obs = np.zeros((size, obs_dim), np.float32)
        self.actions = np.zeros(size, np.int64)
        self.rewards = np.zeros(size, np.float32)
        self.dones = np.zeros(size, np.float32)
        self.size, self.n, self.pos, self.rng = size, 0, 0, rng

    def add(self, obs, next_obs, action, reward, done):
        i = self.pos
        self.obs[i], self.next_obs[i], self.actions[i] = obs, next_obs, action
        self.rewards[i], self.dones[i] = reward, done
        self.pos = (self.pos + 1) % self.size
        self.n = min(self.n + 1, self.size)

    def sample(self, k):
        i = self.rng.integers(0, self.n, k)
        return self.obs[i], self.next_obs[i], self.actions[i], self.rewards[i], self.dones[i]


def linear_schedule(start_e, end_e, duration, t):
    return max(start_e + (end_e - start_e) * t / max(duration, 1), end_e)


def evaluate(q, args):
    """Greedy Q values shared with the pilot by equation 3; success and crash rates."""
    env = gym.make(ID)
    outcomes = []
    for ep in range(args.eval_episodes):
        obs, info = env.reset(seed=10_000 + args.seed * 1_000 + ep)
        while True:
            values = q(obs[None].astype(np.float32))[0]
            action = shared_autonomy.shared_action(
                [float(v) for v in values], int(info["pilot_action"]), args.alpha)
            obs, _, term, trunc, info = env.step(action)
            if term or trunc:
                outcomes.append(info["outcome"])
                break
    env.close()
    n = max(len(outcomes), 1)
    return outcomes.count("success") / n, outcomes.count("crash") / n


def main():
    args = parse_args()
    rng = np.random.default_rng(args.seed)
    envs = gym.make_vec(ID, num_envs=args.num_envs)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs_dim = envs.single_observation_space.shape[0]
    n_actions = envs.single_action_space.n
    q = QNetwork(obs_dim, n_actions, args.hidden, rng)
    target = QNetwork(obs_dim, n_actions, args.hidden, rng)
    target.copy_from(q)
    opt = Adam(q.params, args.learning_rate)
    rb = ReplayBuffer(args.buffer_size, obs_dim, rng)
    envs.action_space.seed(args.seed)

    start = time.time()
    obs, _ = envs.reset(seed=args.seed)
    # Which environments' last step ended an episode: their next step is the autoreset.
    autoreset = np.zeros(args.num_envs, bool)
    episodes, stored, skipped, losses = [], 0, 0, []
    returns = np.zeros(args.num_envs)
    steps = args.total_timesteps // args.num_envs
    for global_step in range(steps):
        epsilon = linear_schedule(args.start_e, args.end_e,
                                  args.exploration_fraction * steps, global_step)
        if rng.random() < epsilon:
            actions = envs.action_space.sample()
        else:
            actions = q(obs.astype(np.float32)).argmax(1)
        next_obs, rewards, terms, truncs, infos = envs.step(actions)
        for i in range(args.num_envs):
            if autoreset[i]:
                skipped += 1  # the reset step: no transition
                continue
            rb.add(obs[i], next_obs[i], actions[i], rewards[i], terms[i])
            stored += 1
            returns[i] += rewards[i]
            if terms[i] or truncs[i]:
                episodes.append({"return": float(returns[i]),
                                 "outcome": infos["outcome"][i]})
                returns[i] = 0.0
        autoreset = terms | truncs
        obs = next_obs

        if global_step * args.num_envs > args.learning_starts and global_step % args.train_frequency == 0:
            o, no, a, r, d = rb.sample(args.batch_size)
            y = r + args.gamma * target(no).max(1) * (1 - d)
            values, cache = q.forward(o)
            chosen = values[np.arange(args.batch_size), a]
            dq = np.zeros_like(values)
            dq[np.arange(args.batch_size), a] = 2 * (chosen - y) / args.batch_size
            opt.step(q.params, q.grads(cache, dq))
            losses.append(float(np.mean((chosen - y) ** 2)))
        if global_step % args.target_network_frequency == 0:
            target.copy_from(q)
        if episodes and global_step % 1000 == 0:
            last = episodes[-20:]
            print(f"step {global_step * args.num_envs}: {len(episodes)} episodes, "
                  f"mean return of the last {len(last)} "
                  f"{np.mean([e['return'] for e in last]):.1f}, epsilon {epsilon:.2f}, "
                  f"{int(global_step * args.num_envs / (time.time() - start))} steps/s")
    envs.close()

    success, crash = evaluate(q, args)
    summary = {
        "args": dataclasses.asdict(args),
        "episodes": len(episodes),
        "stored_transitions": stored,
        "autoreset_steps_skipped": skipped,
        "updates": len(losses),
        "last_loss": losses[-1] if losses else None,
        "shared_control": {"alpha": args.alpha, "episodes": args.eval_episodes,
                           "success": success, "crash": crash},
    }
    print(f"shared control at alpha {args.alpha}: success {success:.2f}, crash {crash:.2f} "
          f"over {args.eval_episodes} episodes")
    if args.summary:
        with open(args.summary, "w") as f:
            json.dump(summary, f, indent=2)


if __name__ == "__main__":
    main()
