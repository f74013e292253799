"""Compare our lander with Gymnasium's LunarLander-v3 on the same work.

1. Trajectories: the same initial push, engine dispersion off on both sides, the same scripted
   action sequences; hull pose and velocity compared tick by tick until the first contact.
2. Distributions: 1000 random-policy episodes on each (their own random streams); episode
   length, outcome and return compared.

Our simulator is driven through `sa drive`; Gymnasium is patched only through its random
generator (a stand-in that returns the chosen push and zero dispersion), never its physics.
Run it with scripts/fidelity.sh, which installs Gymnasium in a virtual environment.
"""

import argparse
import json
import math
import subprocess
import sys

import numpy as np
import gymnasium as gym

# Gymnasium's scale (pixels per metre) and viewport, to turn observations back into metres.
SCALE, W, H, FPS = 30.0, 20.0, 400.0 / 30.0, 50
LEG_DOWN = 18.0 / SCALE


def obs_to_state(o):
    """Hull x, y (m), vx, vy (m/s), angle (rad), angular velocity (rad/s) from an observation."""
    return np.array([
        o[0] * W / 2 + W / 2,
        o[1] * H / 2 + H / 4 + LEG_DOWN,
        o[2] * FPS / (W / 2),
        o[3] * FPS / (H / 2),
        o[4],
        o[5] * FPS / 20.0,
    ])


class PinnedRandom:
    """Stands in for the environment's numpy Generator: real terrain draws, a chosen push,
    zero dispersion."""

    def __init__(self, seed, push):
        self.real = np.random.default_rng(seed)
        self.push = list(push)

    def uniform(self, low=0.0, high=1.0, size=None):
        if size is not None:
            return self.real.uniform(low, high, size)
        if high == 1000 or high == 1000.0:
            return self.push.pop(0)
        if low == -1.0 and high == 1.0:
            return 0.0
        return self.real.uniform(low, high)

    def integers(self, *a, **k):
        return self.real.integers(*a, **k)


class Ours:
    def __init__(self, sa):
        self.p = subprocess.Popen([sa, "drive"], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True)

    def ask(self, req):
        self.p.stdin.write(json.dumps(req) + "\n")
        self.p.stdin.flush()
        r = json.loads(self.p.stdout.readline())
        if not r["ok"]:
            raise RuntimeError(r["error"])
        return r


def scripts(n):
    rng = np.random.default_rng(1234)
    return {
        "no-op": [0] * n,
        "main engine": [2] * n,
        "left engine": [1] * n,
        "right engine": [3] * n,
        "main/right alternating": [2, 3] * (n // 2),
        "main/left, 3 on 1 off": ([2, 2, 2, 1] * n)[:n],
        "random sequence": list(rng.integers(0, 4, n)),
    }


def compare_trajectories(ours, pushes, n):
    ours.ask({"cmd": "make", "scene": "lander", "config": {"task": "gym", "dispersion": False}})
    env = gym.make("LunarLander-v3").unwrapped
    rows = []
    for push in pushes:
        for name, acts in scripts(n).items():
            env._np_random = PinnedRandom(0, push)
            go, _ = env.reset()
            mo = ours.ask({"cmd": "reset", "seed": 0, "push": list(push)})["obs"]
            errs = [np.abs(obs_to_state(go) - obs_to_state(mo))]
            steps = 0
            for a in acts:
                go, _, gdone, _, _ = env.step(int(a))
                r = ours.ask({"cmd": "step", "action": int(a)})
                mo = r["obs"]
                contact = go[6] or go[7] or mo[6] or mo[7] or gdone or r["outcome"]
                if contact:
                    break
                errs.append(np.abs(obs_to_state(go) - obs_to_state(mo)))
                steps += 1
            e = np.array(errs)
            rows.append((push, name, steps, e[:, 0:2].max(), e[:, 4].max(), e[:, 2:4].max(),
                         e[:, 5].max()))
    return rows


def gym_random_episodes(n, seed):
    env = gym.make("LunarLander-v3")
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        env.reset(seed=seed + i)
        ret, steps = 0.0, 0
        while True:
            _, r, term, trunc, _ = env.step(int(rng.integers(0, 4)))
            ret += r
            steps += 1
            if term or trunc:
                if trunc:
                    outcome = "timeout"
                elif r == 100:
                    outcome = "at_rest"
                else:
                    outcome = "crash"
                break
        out.append((steps, outcome, ret))
    return out


def our_random_episodes(sa, n, seed):
    res = subprocess.run([sa, "play", "--gym", "--policy", "random", "--episodes", str(n),
                          "--seed", str(seed), "--json"], check=True, capture_output=True,
                         text=True)
    out = []
    for line in res.stdout.splitlines():
        r = json.loads(line)
        o = r["outcome"]
        outcome = {"crash": "crash", "out_of_bounds": "crash", "timeout": "timeout"}.get(
            o, "at_rest")
        out.append((r["steps"], outcome, r["return"]))
    return out


def heuristic_episode(env, seed):
    """One episode of Gymnasium's heuristic controller on a Gymnasium-API env: its length, its
    last reward, its return and whether it was truncated."""
    from gymnasium.envs.box2d.lunar_lander import heuristic
    o, _ = env.reset(seed=seed)
    ret, steps = 0.0, 0
    while True:
        o, r, term, trunc, _ = env.step(heuristic(env.unwrapped, o))
        ret += r
        steps += 1
        if term or trunc:
            return steps, r, ret, trunc


def heuristic_episodes(ours, n, seed):
    """Gymnasium's own heuristic controller flying both simulators (its land-and-rest test)."""
    from gymnasium.envs.box2d.lunar_lander import heuristic
    env = gym.make("LunarLander-v3")
    gout = []
    for i in range(n):
        steps, r, ret, trunc = heuristic_episode(env, seed + i)
        outcome = "timeout" if trunc else ("at_rest" if r == 100 else "crash")
        gout.append((steps, outcome, ret))
    ours.ask({"cmd": "make", "scene": "lander", "config": {"task": "gym"}})
    oout = []
    for i in range(n):
        o = ours.ask({"cmd": "reset", "seed": seed + i})["obs"]
        ret = 0.0
        while True:
            r = ours.ask({"cmd": "step", "action": int(heuristic(env.unwrapped, np.array(o)))})
            o = r["obs"]
            ret += sum(r["reward"].values())
            if r["outcome"]:
                outcome = {"crash": "crash", "out_of_bounds": "crash",
                           "timeout": "timeout"}.get(r["outcome"], "at_rest")
                break
        oout.append((r["steps"], outcome, ret))
    return gout, oout


def continuous_heuristic(n, seed, gravity):
    """Gymnasium's heuristic controller, which answers with throttles when the environment is
    continuous, on Gymnasium's continuous LunarLander-v3 and on ours through the Python
    package (the line-driver has no throttles): returns of both, episode by episode."""
    import shared_autonomy  # noqa: F401  (registers our ids)

    def returns(env_id):
        env = gym.make(env_id, continuous=True, gravity=gravity)
        return np.array([heuristic_episode(env, seed + i)[::2] for i in range(n)])

    return returns("LunarLander-v3"), returns("shared_autonomy/LunarLander-v0")


def summarize(eps):
    steps = np.array([e[0] for e in eps], dtype=float)
    rets = np.array([e[2] for e in eps], dtype=float)
    n = len(eps)
    frac = {k: sum(1 for e in eps if e[1] == k) / n for k in ("crash", "at_rest", "timeout")}
    return steps, rets, frac


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sa", default="target/release/sa")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=60)
    args = ap.parse_args()

    ours = Ours(args.sa)
    pushes = [(0.0, 0.0), (600.0, -400.0), (-900.0, 300.0)]
    rows = compare_trajectories(ours, pushes, args.steps)
    print("## Trajectories before first contact (dispersion off, same push)\n")
    print("| push (N) | actions | ticks compared | max position error (m) | max angle error (rad) "
          "| max velocity error (m/s) | max angular velocity error (rad/s) |")
    print("|---|---|---|---|---|---|---|")
    for push, name, steps, ep, ea, ev, ew in rows:
        print(f"| {push[0]:.0f}, {push[1]:.0f} | {name} | {steps} | {ep:.4f} | {ea:.4f} "
              f"| {ev:.4f} | {ew:.4f} |")

    g = summarize(gym_random_episodes(args.episodes, 0))
    o = summarize(our_random_episodes(args.sa, args.episodes, 0))
    print(f"\n## {args.episodes} random-policy episodes each\n")
    print("| measure | Gymnasium | ours | ratio |")
    print("|---|---|---|---|")

    def row(name, a, b):
        ratio = b / a if a else float("nan")
        print(f"| {name} | {a:.3f} | {b:.3f} | {ratio:.3f} |")

    row("mean episode length (ticks)", g[0].mean(), o[0].mean())
    row("median episode length (ticks)", float(np.median(g[0])), float(np.median(o[0])))
    row("std episode length", g[0].std(), o[0].std())
    row("mean return", g[1].mean(), o[1].mean())
    row("std return", g[1].std(), o[1].std())
    for k in ("crash", "at_rest", "timeout"):
        row(f"fraction {k}", g[2][k], o[2][k])
    se = math.sqrt(g[1].var() / len(g[1]) + o[1].var() / len(o[1]))
    print(f"\nDifference of mean returns: {o[1].mean() - g[1].mean():.2f} "
          f"(standard error {se:.2f}).")

    n_h = max(args.episodes // 10, 10)
    gh, oh = heuristic_episodes(ours, n_h, 0)
    g, o = summarize(gh), summarize(oh)
    print(f"\n## Gymnasium's heuristic controller, {n_h} episodes each\n")
    print("| measure | Gymnasium | ours | ratio |")
    print("|---|---|---|---|")
    row("mean episode length (ticks)", g[0].mean(), o[0].mean())
    row("mean return", g[1].mean(), o[1].mean())
    for k in ("crash", "at_rest", "timeout"):
        row(f"fraction {k}", g[2][k], o[2][k])

    try:
        import shared_autonomy  # noqa: F401
    except ImportError:
        print("\n(The continuous lander's comparison needs the Python package: "
              "pip install ./python)")
        return 0
    print(f"\n## Gymnasium's heuristic controller on the continuous lander, {n_h} episodes each\n")
    print("| gravity | measure | Gymnasium | ours | ratio |")
    print("|---|---|---|---|---|")
    for gravity in (-10.0, -7.0):
        gc, oc = continuous_heuristic(n_h, 0, gravity)
        for name, a, b in (("mean episode length (ticks)", gc[:, 0].mean(), oc[:, 0].mean()),
                           ("mean return", gc[:, 1].mean(), oc[:, 1].mean()),
                           ("fraction of returns above 200", (gc[:, 1] > 200).mean(),
                            (oc[:, 1] > 200).mean())):
            print(f"| {gravity:g} | {name} | {a:.3f} | {b:.3f} | {b / a if a else float('nan'):.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
