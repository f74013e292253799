"""Train a copilot in PyTorch on the paper's assisted lander, then fly it in the Rust copilot.

The environment is the paper's copilot MDP with a simulated laggy pilot inside: the
observation is [state; one-hot of the pilot's action], ``info["pilot_action"]`` is the action
the pilot asks for, and ``shared_autonomy.shared_action`` applies the paper's control-sharing
rule (tolerance alpha) to the network's Q values. The training loop is a plain double DQN with
the Rust learner's defaults (Adam 1e-4, Huber threshold 100, target copied every 1,500
updates, epsilon from 1 to 0.02 over 50,000 steps; `src/agent/dqn.rs` says why).

The trained network is saved as safetensors in the layout the Rust copilot reads (PyTorch's
``nn.Linear`` tensors under ``q.{l}``, the record embedded) and evaluated greedily by the Rust
core with ``shared_autonomy.evaluate_copilot``.

    pip install ./python torch safetensors
    python python/examples/train_copilot_torch.py --episodes 300 --out copilot.safetensors
"""

import argparse
import json
import random
from collections import deque

import gymnasium as gym
import numpy as np
import torch
from safetensors.torch import save_file

import shared_autonomy


def network(sizes):
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
        if i + 2 < len(sizes):
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers)


def save_for_rust(q, sizes, path, alpha, seed):
    """The Rust copilot's file: q.{l} and target.{l} as nn.Linear, a fresh Adam state."""
    linears = [m for m in q if isinstance(m, torch.nn.Linear)]
    tensors, n = {}, 0
    for l, lin in enumerate(linears):
        for prefix in ("q", "target"):
            tensors[f"{prefix}.{l}.weight"] = lin.weight.detach().contiguous().clone()
            tensors[f"{prefix}.{l}.bias"] = lin.bias.detach().contiguous().clone()
        n += lin.weight.numel() + lin.bias.numel()
    tensors["adam.m"] = torch.zeros(n)
    tensors["adam.v"] = torch.zeros(n)
    record = {"format_version": 1, "scene": "lander", "input_mode": "one_hot", "sizes": sizes,
              "alpha": alpha, "env_steps": 0, "updates": 0, "adam_t": 0, "seed": seed,
              "crate_version": shared_autonomy.__version__}
    save_file(tensors, path, metadata={"copilot": json.dumps(record)})


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pilot", default="laggy")
    ap.add_argument("--alpha", type=float, default=0.8)
    ap.add_argument("--episodes", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="copilot.safetensors")
    ap.add_argument("--eval-episodes", type=int, default=100)
    args = ap.parse_args()

    torch.manual_seed(args.seed)
    random.seed(args.seed)
    torch.set_num_threads(1)
    env = gym.make("shared_autonomy/AssistedLunarLander-v0", pilot=args.pilot)
    sizes = [int(env.observation_space.shape[0]), 64, 64, int(env.action_space.n)]
    q, target = network(sizes), network(sizes)
    target.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=1e-4)
    replay = deque(maxlen=50_000)
    steps, updates, outcomes = 0, 0, []

    for ep in range(args.episodes):
        obs, info = env.reset(seed=args.seed * 100_003 + ep)
        while True:
            eps = max(0.02, 1.0 - 0.98 * steps / 50_000)
            with torch.no_grad():
                values = q(torch.as_tensor(obs)).numpy()
            if random.random() < eps:
                values = np.random.default_rng(steps).normal(size=values.shape).astype(np.float32)
            # The paper's control sharing: the feasible action closest to the pilot's.
            action = shared_autonomy.shared_action(values, info["pilot_action"], args.alpha)
            next_obs, reward, term, trunc, info = env.step(action)
            replay.append((obs, action, reward, next_obs, term))
            obs, steps = next_obs, steps + 1
            if len(replay) >= 1_000:
                batch = random.sample(replay, 32)
                o, a, r, o2, d = (torch.as_tensor(np.array(x)) for x in zip(*batch))
                with torch.no_grad():
                    best = q(o2).argmax(1, keepdim=True)  # double DQN
                    y = r.float() + 0.99 * (1 - d.float()) * target(o2).gather(1, best).squeeze(1)
                pred = q(o).gather(1, a.long().unsqueeze(1)).squeeze(1)
                loss = torch.nn.functional.huber_loss(pred, y, delta=100.0)
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(q.parameters(), 10.0)
                opt.step()
                updates += 1
                if updates % 1_500 == 0:
                    target.load_state_dict(q.state_dict())
            if term or trunc:
                outcomes.append(info["outcome"])
                break
        if (ep + 1) % 50 == 0:
            last = outcomes[-50:]
            print(f"episode {ep + 1}: last 50 success {last.count('success') / 50:.2f}, "
                  f"crash {sum(o in ('crash', 'out_of_bounds') for o in last) / 50:.2f}")

    save_for_rust(q, sizes, args.out, args.alpha, args.seed)
    alone = shared_autonomy.evaluate_copilot(args.out, args.pilot, 1.0, args.eval_episodes, seed=99)
    helped = shared_autonomy.evaluate_copilot(args.out, args.pilot, args.alpha, args.eval_episodes, seed=99)
    print(f"saved {args.out}; the Rust copilot over {args.eval_episodes} episodes (seed 99):")
    print(f"  {args.pilot} pilot alone       success {alone['success']:.2f} crash {alone['crash']:.2f}")
    print(f"  with the copilot, alpha {args.alpha}: success {helped['success']:.2f} crash {helped['crash']:.2f}")


if __name__ == "__main__":
    main()
