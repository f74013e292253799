"""Steps per second through the Python API, measured side by side in one run.

Prints, for random actions drawn before timing (so only the environments are timed):

- Gymnasium's LunarLander-v3 (Box2D), one environment through ``gymnasium.make``;
- ours, ``shared_autonomy/LunarLander-v0`` (the same task on the Rust core), one environment
  through ``gymnasium.make`` (with Gymnasium's wrappers) and unwrapped;
- ours, the vector environment of N scenes on 1 and 2 threads;
- EnvPool's LunarLander on 1 and 2 threads, when EnvPool is installed;
- Gymnasium's SyncVectorEnv of N LunarLander-v3, the reference for the vector env;
- the floor: what any environment reaches through the same path, with no simulation. A
  trivial Python environment through ``gymnasium.make`` and unwrapped, and ``_core._Floor``,
  a Rust step that returns what ours returns (a fresh observation array and an info with the
  same keys) through PyO3. Ours is printed as a share of the floor of its path, and of what
  the floor and the simulation allow together (the same environment stepped from Rust,
  ``_core._native_speed``, whose time a step through Python adds to the floor's).

Targets (issue: Python package): one environment at least 20x Gymnasium; the vector
environment on two threads at least as fast as EnvPool's best. Each figure is the best of
``--repeats`` rounds, each round running every figure once (interleaved, so that a slow
stretch of a shared machine falls on all alike); ratios are against the Gymnasium figure of
the same run.

Run with scripts/bench-python.sh (a release build of the package).
"""

import argparse
import platform
import time

import gymnasium as gym
import numpy as np

import shared_autonomy


class TrivialEnv(gym.Env):
    """The Python floor: a LunarLander-shaped environment that simulates nothing."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (8,), np.float32)
        self.action_space = gym.spaces.Discrete(4)
        self._obs = np.zeros(8, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs, {}

    def step(self, action):
        return self._obs, 0.0, False, False, {}


class FloorEnv(gym.Env):
    """The PyO3 floor: our env's Python layer over a Rust step that simulates nothing."""

    def __init__(self):
        from shared_autonomy import _core
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (8,), np.float32)
        self.action_space = gym.spaces.Discrete(4)
        self._core = _core._Floor(8)
        # As ours binds it: the core's step, no Python frame in between.
        self.step = self._core.step

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._core.reset(seed)


gym.register("bench/Trivial-v0", entry_point=TrivialEnv, max_episode_steps=1000,
             disable_env_checker=True)
gym.register("bench/Floor-v0", entry_point=FloorEnv, max_episode_steps=1000,
             disable_env_checker=True)


def best_of(repeats, fn):
    best = 0.0
    for _ in range(repeats):
        steps, seconds = fn()
        best = max(best, steps / seconds)
    return best


def single(env, steps, seed):
    actions = np.random.default_rng(seed).integers(0, env.action_space.n, size=steps).tolist()
    step = env.step

    def run():
        env.reset(seed=seed)
        t = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = step(a)
            if term or trunc:
                env.reset()
        return steps, time.perf_counter() - t

    return run


def vector(env, num_envs, batches, seed, n_actions):
    actions = np.random.default_rng(seed).integers(0, n_actions, size=(batches, num_envs))

    def run():
        env.reset(seed=seed)
        t = time.perf_counter()
        for a in actions:
            env.step(a)
        return batches * num_envs, time.perf_counter() - t

    return run


def envpool_runs(num_envs, batches, seed, repeats):
    try:
        import envpool
    except ImportError:
        return None
    out = {}
    for threads in (1, 2):
        for task in ("LunarLander-v3", "LunarLander-v2"):
            try:
                env = envpool.make_gymnasium(task, num_envs=num_envs, num_threads=threads, seed=seed)
                break
            except Exception:  # noqa: BLE001 - the task names differ between EnvPool versions
                env = None
        if env is None:
            return None
        n = env.action_space.n
        actions = np.random.default_rng(seed).integers(0, n, size=(batches, num_envs))

        def run():
            env.reset()
            t = time.perf_counter()
            for a in actions:
                env.step(a)
            return batches * num_envs, time.perf_counter() - t

        out[threads] = best_of(repeats, run)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=100_000, help="steps per single-env run")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--batches", type=int, default=2_000, help="vector steps per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    # Every figure's runs are interleaved, one of each per round, so that a slow stretch of
    # a shared machine falls on all of them alike; each figure is its best round.
    runs = {}
    runs["Gymnasium LunarLander-v3, gymnasium.make"] = single(
        gym.make("LunarLander-v3"), args.steps, args.seed)
    for name, env_id in (("trivial Python env", "bench/Trivial-v0"), ("PyO3 floor", "bench/Floor-v0")):
        made = gym.make(env_id, disable_env_checker=False)
        runs[f"floor: {name}, gymnasium.make"] = single(made, args.steps, args.seed)
        runs[f"floor: {name}, unwrapped"] = single(made.unwrapped, args.steps, args.seed)
    ours = gym.make("shared_autonomy/LunarLander-v0")
    runs["ours, gymnasium.make (wrappers included)"] = single(ours, args.steps, args.seed)
    runs["ours, unwrapped"] = single(ours.unwrapped, args.steps, args.seed)
    actions = np.random.default_rng(args.seed).integers(0, 4, size=args.steps).tolist()
    runs["ours, the same environment stepped from Rust (no Python)"] = lambda: (
        args.steps, args.steps / shared_autonomy._core._native_speed("gym-lander", actions, args.seed))
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("LunarLander-v3") for _ in range(args.num_envs)])
    sync_batches = max(1, args.batches // 10)
    runs[f"Gymnasium SyncVectorEnv, {args.num_envs} LunarLander-v3"] = vector(
        sync, args.num_envs, sync_batches, args.seed, 4)
    for threads in (1, 2):
        env = shared_autonomy.SharedAutonomyVectorEnv(args.num_envs, scene="gym-lander", threads=threads)
        runs[f"ours, vector env, {args.num_envs} envs, {threads} thread(s)"] = vector(
            env, args.num_envs, args.batches, args.seed, 4)
    best = dict.fromkeys(runs, 0.0)
    for _ in range(args.repeats):
        for name, run in runs.items():
            steps, seconds = run()
            best[name] = max(best[name], steps / seconds)
    rows = list(best.items())
    gym_single = best["Gymnasium LunarLander-v3, gymnasium.make"]
    floors = {(name, path): best[f"floor: {name}, {label}"]
              for name in ("trivial Python env", "PyO3 floor")
              for path, label in (("make", "gymnasium.make"), ("unwrapped", "unwrapped"))}
    ours_make = best["ours, gymnasium.make (wrappers included)"]
    ours_bare = best["ours, unwrapped"]
    native = best["ours, the same environment stepped from Rust (no Python)"]
    gym_sync = best[f"Gymnasium SyncVectorEnv, {args.num_envs} LunarLander-v3"]
    vec = {t: best[f"ours, vector env, {args.num_envs} envs, {t} thread(s)"] for t in (1, 2)}
    pool = envpool_runs(args.num_envs, args.batches, args.seed, args.repeats)
    if pool:
        for threads, v in pool.items():
            rows.append((f"EnvPool LunarLander, {args.num_envs} envs, {threads} thread(s)", v))

    print(f"# Python API speed ({platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, gymnasium {gym.__version__}, "
          f"best of {args.repeats}, seed {args.seed})\n")
    print("| environment | steps/s | x Gymnasium |")
    print("|---|---|---|")
    for name, v in rows:
        print(f"| {name} | {v:,.0f} | {v / gym_single:.1f} |")
    for path, ours_v in (("make", ours_make), ("unwrapped", ours_bare)):
        floor = floors[("PyO3 floor", path)]
        # Nothing bound like ours passes the floor's cost and the simulation's together.
        ceiling = 1.0 / (1.0 / floor + 1.0 / native)
        print(f"\none environment, {path}: {ours_v / gym_single:.1f}x Gymnasium "
              f"(target 20x: {'met' if ours_v >= 20 * gym_single else 'missed'}); "
              f"the PyO3 floor of this path is {floor / gym_single:.1f}x, ours {ours_v / floor:.0%} of it "
              f"(the trivial Python env: {floors[('trivial Python env', path)] / gym_single:.1f}x); "
              f"the floor and the simulation together allow {ceiling / gym_single:.1f}x, "
              f"ours {ours_v / ceiling:.0%} of that")
    best_vec = max(vec.values())
    print(f"vector env: {best_vec / gym_sync:.1f}x Gymnasium's SyncVectorEnv "
          f"(target 20x: {'met' if best_vec >= 20 * gym_sync else 'missed'}); "
          f"2 threads {vec[2] / vec[1]:.2f}x 1 thread")
    if pool:
        best_pool = max(pool.values())
        print(f"vector env on 2 threads: {vec[2]:,.0f} steps/s against EnvPool's best "
              f"{best_pool:,.0f} ({'met' if vec[2] >= best_pool else 'missed'})")
    else:
        print("EnvPool is not installed: the vector target was not measured "
              "(pip install envpool, then run again)")


if __name__ == "__main__":
    main()
