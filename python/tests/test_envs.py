"""The package against Gymnasium's checks and the Rust core's golden hashes."""

import os
import re
import struct
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import Error, InvalidAction, ResetNeeded
from gymnasium.utils.env_checker import check_env

import shared_autonomy
from shared_autonomy import _core

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.filterwarnings("ignore:.*maximum value is infinity")


def gymnasium_vector(kind, env_id, mode, n=2):
    """Gymnasium's own vector envs over an id: SyncVectorEnv, AsyncVectorEnv (subprocesses,
    which pickle what they are given) or make_vec's sync mode."""
    autoreset = gym.vector.AutoresetMode[mode.upper()]
    if kind == "make_vec":
        return gym.make_vec(env_id, n, vectorization_mode="sync",
                            vector_kwargs={"autoreset_mode": autoreset})
    cls = gym.vector.SyncVectorEnv if kind == "sync" else gym.vector.AsyncVectorEnv
    return cls([lambda: gym.make(env_id) for _ in range(n)], autoreset_mode=autoreset)


@pytest.mark.parametrize("env_id", sorted(shared_autonomy.IDS))
@pytest.mark.parametrize("mode", ["next_step", "same_step"])
@pytest.mark.parametrize("kind", ["sync", "async", "make_vec"])
def test_gymnasiums_vector_envs_run_5000_steps_through_unseeded_autoresets_and_close(kind, env_id, mode):
    # An unseeded autoreset's seed is a full u64: as a Python int in `info["seed"]` it
    # overflowed the C long array SyncVectorEnv builds (OverflowError at vector step 66), and
    # AsyncVectorEnv raised the same, then hung in close().
    envs = gymnasium_vector(kind, env_id, mode)
    envs.reset(seed=0)
    envs.action_space.seed(0)
    seeds, ended = set(), 0
    for _ in range(5000):
        _, _, term, trunc, info = envs.step(envs.action_space.sample())
        ended += int((term | trunc).sum())
        if "seed" in info:
            seeds.update(int(s) for s, m in zip(info["seed"], info["_seed"]) if m)
    if kind == "async":
        envs.close(timeout=30)
    else:
        envs.close()
    assert ended > 2, "the autoresets went untested"
    assert any(s >= 2**63 for s in seeds) or len(seeds) > 2, sorted(seeds)[:4]


def test_an_info_seed_replays_its_episode():
    env = gym.make("shared_autonomy/LunarLander-v0")
    env.reset(seed=3)
    env.unwrapped.reset()
    _, info = env.unwrapped.reset()
    seed = info["seed"]
    assert isinstance(seed, shared_autonomy.envs.EpisodeSeed) and isinstance(seed, int)
    obs, _ = env.unwrapped.reset(seed=seed)
    again, _ = env.unwrapped.reset(seed=int(seed))
    assert np.array_equal(obs, again)


def test_an_info_serialises_to_json_as_gymnasiums_do():
    """json.dumps(info) raised on the numpy.uint64 seed; Gymnasium's lander's infos are
    empty, so an info here must dump as plain JSON too, seeds past 2**63 included."""
    import json

    env = gym.make("shared_autonomy/AssistedLunarLander-v0")
    _, info = env.reset(seed=2**64 - 1)
    assert json.loads(json.dumps(info))["seed"] == 2**64 - 1
    _, _, _, _, info = env.step(0)
    assert json.loads(json.dumps(info))["seed"] == 2**64 - 1
    json.dumps(gym.make("LunarLander-v3").reset(seed=0)[1])


@pytest.mark.parametrize("env_id", sorted(shared_autonomy.IDS))
def test_check_env_passes_for_every_id(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs in env.observation_space
    assert "goal" in info and "seed" in info


class Fnv1a:
    """The Rust core's FNV-1a over the bits of every value (src/sim/hash.rs)."""

    def __init__(self):
        self.h = 0xCBF29CE484222325

    def bytes(self, b):
        for x in b:
            self.h = ((self.h ^ x) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF

    def f32s(self, values):
        self.bytes(np.asarray(values, dtype=np.float32).tobytes())


def golden_hash(env, seed, episodes, max_steps):
    """What src/golden.rs hashes, played through the Gymnasium API."""
    h = Fnv1a()
    n = env.action_space.n
    actions = iter(_core.golden_actions(seed, episodes * max_steps, n))
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        h.f32s(obs)
        h.f32s(info["goal"])
        steps = 0
        for _ in range(max_steps):
            obs, _, term, trunc, info = env.step(next(actions))
            steps += 1
            h.f32s(obs)
            h.f32s([info["reward_general"], info["reward_feedback"], info["reward_goal_shaping"]])
            if term or trunc:
                h.bytes(info["outcome"].encode())
                break
        h.bytes(struct.pack("<I", steps))
    return h.h


@pytest.mark.parametrize(
    "name, env_id, kwargs, seed, episodes, max_steps",
    [
        ("PAPER_LANDER", "shared_autonomy/LunarLanderPaper-v0", {}, 11, 4, 1000),
        ("GYM_LANDER_WIND", "shared_autonomy/LunarLander-v0", {"enable_wind": True}, 5, 4, 1000),
        ("QUADROTOR", "shared_autonomy/Quadrotor-v0", {}, 3, 20, 450),
    ],
)
def test_the_same_seed_gives_the_rust_golden_trajectory_hash(name, env_id, kwargs, seed, episodes, max_steps):
    env = gym.make(env_id, **kwargs)
    assert golden_hash(env, seed, episodes, max_steps) == _core.GOLDEN[name]


def fidelity_heuristic_rates():
    """Our column of docs/fidelity.md's table for Gymnasium's heuristic controller."""
    text = (ROOT / "docs/fidelity.md").read_text()
    section = text.split("## Gymnasium's heuristic controller", 1)[1].split("\n## ", 1)[0]
    episodes = int(re.search(r"(\d+) episodes each", section).group(1))
    rows = dict(re.findall(r"\| (fraction \w+|mean return) \| [-\d.]+ \| ([-\d.]+) \|", section))
    return episodes, {k: float(v) for k, v in rows.items()}


def heuristic_episode(env, seed):
    """One episode of Gymnasium's heuristic controller (which answers with throttles when the
    env is continuous): the return, whether it was truncated, the last info."""
    from gymnasium.envs.box2d.lunar_lander import heuristic

    obs, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        obs, r, term, trunc, info = env.step(heuristic(env.unwrapped, obs))
        total += r
        if term or trunc:
            return total, trunc, info


def test_gymnasiums_heuristic_lands_our_gymnasium_lander_as_docs_fidelity_reports():
    episodes, reported = fidelity_heuristic_rates()
    env = gym.make("shared_autonomy/LunarLander-v0")
    counts = {"at_rest": 0, "crash": 0, "timeout": 0}
    returns = []
    for i in range(episodes):
        total, trunc, info = heuristic_episode(env, i)
        o = info["outcome"]
        counts["timeout" if trunc else "crash" if o in ("crash", "out_of_bounds") else "at_rest"] += 1
        returns.append(total)
    one = 1.0 / episodes + 1e-9
    assert abs(counts["at_rest"] / episodes - reported["fraction at_rest"]) <= one, counts
    assert abs(counts["crash"] / episodes - reported["fraction crash"]) <= one, counts
    assert abs(np.mean(returns) - reported["mean return"]) < 5.0


def test_a_bad_action_raises_invalid_action_and_changes_nothing():
    env = gym.make("shared_autonomy/LunarLanderPaper-v0")
    obs, _ = env.reset(seed=4)
    for bad in (-1, 6, 2**40, 1.5, "up", None, np.array([1, 2])):
        with pytest.raises(InvalidAction):
            env.step(bad)
    # The refused actions left the episode at its first step: the next step is the one a
    # fresh environment takes from the same seed.
    first, *_, info = env.step(np.int64(1))
    assert info["steps"] == 1
    ref = gym.make("shared_autonomy/LunarLanderPaper-v0")
    again, _ = ref.reset(seed=4)
    expected, *_ = ref.step(1)
    np.testing.assert_array_equal(obs, again)
    np.testing.assert_array_equal(first, expected)


def test_a_bad_seed_raises_gymnasiums_error():
    env = gym.make("shared_autonomy/Quadrotor-v0")
    for bad in (-1, "seven", 1.5):
        with pytest.raises(Error):
            env.reset(seed=bad)


def test_a_step_before_any_reset_says_so_not_that_the_episode_ended():
    # It said "the episode has ended" of an episode never begun.
    for env in [shared_autonomy.SharedAutonomyEnv("lander"),
                shared_autonomy.SharedAutonomyEnv("lander", pilot="laggy")]:
        with pytest.raises(ResetNeeded, match="before reset"):
            env.step(1)


def test_stepping_past_the_end_needs_a_reset():
    env = shared_autonomy.SharedAutonomyEnv("lander", max_episode_steps=3)
    env.reset(seed=1)
    for _ in range(3):
        *_, trunc, info = env.step(1)
    assert trunc and info["outcome"] == "timeout"
    with pytest.raises(ResetNeeded):
        env.step(1)


def test_bad_constructor_arguments_are_refused_with_a_message():
    with pytest.raises(ValueError, match="preset"):
        shared_autonomy.SharedAutonomyEnv("lander", preset="nope")
    with pytest.raises(ValueError, match="unknown field"):
        shared_autonomy.SharedAutonomyEnv("lander", gravty=-3)
    with pytest.raises(ValueError, match="pilot"):
        shared_autonomy.SharedAutonomyEnv("lander", pilot="ghost")
    with pytest.raises(ValueError, match="wind"):
        shared_autonomy.SharedAutonomyEnv("quadrotor", enable_wind=True)
    with pytest.raises(ValueError, match="assisted"):
        shared_autonomy.SharedAutonomyEnv("quadrotor", decoder="bayes")
    with pytest.raises(ValueError, match="goal"):
        shared_autonomy.SharedAutonomyEnv("quadrotor", pilot="laggy", decoder="bayes")


def test_unseeded_resets_are_reproducible_after_a_seed_and_never_repeat():
    env = gym.make("shared_autonomy/LunarLanderPaper-v0")
    a = [env.reset(seed=9)[1]["seed"]] + [env.reset()[1]["seed"] for _ in range(3)]
    b = [env.reset(seed=9)[1]["seed"]] + [env.reset()[1]["seed"] for _ in range(3)]
    assert a == b and len(set(a)) == 4


def test_the_assisted_env_hands_the_pilots_action_to_control_sharing():
    env = gym.make("shared_autonomy/AssistedLunarLander-v0", pilot="laggy")
    obs, info = env.reset(seed=2)
    n = env.unwrapped._core.n_actions
    assert obs.shape == (8 + n,) and obs[8:].sum() == 1.0
    overrides = 0
    while True:
        q = np.zeros(n, dtype=np.float32)
        q[1] = 1.0  # a copilot that prefers the no-op
        a = shared_autonomy.shared_action(q, info["pilot_action"], 0.3)
        overrides += a != info["pilot_action"]
        obs, r, term, trunc, info = env.step(a)
        assert r == pytest.approx(info["reward_general"] + info["reward_feedback"])
        if term or trunc:
            break
    assert overrides > 0
    # Alpha 1 keeps the pilot's action whatever the Q values.
    assert shared_autonomy.shared_action([0, 0, 0, 0, 0, 9.0], 2, 1.0) == 2
    assert shared_autonomy.shared_action([0, 0, 0, 0, 0, 9.0], 2, 0.0) == 5
    with pytest.raises(InvalidAction):
        shared_autonomy.shared_action([0.0] * 6, 6, 0.5)
    with pytest.raises(ValueError):
        shared_autonomy.authors_cascade([0.0] * 5, 1, 0.5)


def test_the_decoded_assisted_env_shows_a_pad_estimate():
    env = gym.make("shared_autonomy/AssistedLunarLander-v0", decoder="bayes")
    obs, _ = env.reset(seed=5)
    assert obs.shape == (9,)
    assert round(float(obs[8]) * 5 + 5) in range(1, 10)


def test_the_vector_env_matches_single_envs_and_resets_on_the_next_step():
    n = 6
    vec = gym.make_vec("shared_autonomy/LunarLanderPaper-v0", num_envs=n, vectorization_mode="vector_entry_point")
    singles = [gym.make("shared_autonomy/LunarLanderPaper-v0") for _ in range(n)]
    obs, _ = vec.reset(seed=30)
    single_obs = [e.reset(seed=30 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(0)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(600):
        actions = rng.integers(0, 6, size=n)
        obs, rew, term, trunc, info = vec.step(actions)
        for i, e in enumerate(singles):
            if done[i]:
                # Reset instead of stepped, from the next seed of the environment's stream,
                # which a lone environment's reset() draws too.
                assert info["reset"][i] and rew[i] == 0 and not term[i] and not trunc[i]
                np.testing.assert_array_equal(obs[i], e.reset()[0])
                resets += 1
                continue
            o, r, t, tr, _ = e.step(int(actions[i]))
            np.testing.assert_array_equal(obs[i], o)
            assert (rew[i], term[i], trunc[i]) == (np.float32(r), t, tr)
        done = term | trunc
    assert resets > 0
    with pytest.raises(InvalidAction):
        vec.step(np.full(n, 1.5))
    with pytest.raises(InvalidAction):
        vec.step(np.array([0, 0, 0, 0, 0, 7]))


def test_the_vector_env_gives_the_same_batches_on_any_thread_count():
    def run(threads):
        v = shared_autonomy.SharedAutonomyVectorEnv(5, scene="quadrotor", pilot="noisy", threads=threads)
        v.reset(seed=1)
        rng = np.random.default_rng(2)
        out = []
        for _ in range(200):
            o, r, t, tr, info = v.step(rng.integers(0, 18, size=5))
            out.append((o.copy(), r.copy(), t.copy(), tr.copy(), info["pilot_action"].copy()))
        return out

    a, b = run(1), run(2)
    for x, y in zip(a, b):
        for u, w in zip(x, y):
            np.testing.assert_array_equal(u, w)


def test_rgb_array_renders_the_scene_or_says_why_not():
    env = gym.make("shared_autonomy/LunarLanderPaper-v0", render_mode="rgb_array")
    env.reset(seed=0)
    try:
        frame = env.render()
    except RuntimeError as e:
        if os.environ.get("SA_REQUIRE_RENDER") == "1":
            raise
        assert "adapter" in str(e)
        pytest.skip(f"no graphics adapter here: {e}")
    assert frame.shape == (400, 600, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3
    env.step(2)
    env.step(2)
    assert not np.array_equal(frame, env.render()), "the frame follows the scene"


def write_copilot(path, sizes, rng, input_mode="one_hot", scene="lander"):
    """A copilot file as a PyTorch user writes one: nn.Linear tensors, the record embedded."""
    import json

    from safetensors.numpy import save_file

    tensors = {}
    n = 0
    for l in range(len(sizes) - 1):
        w = rng.normal(0, 0.3, size=(sizes[l + 1], sizes[l])).astype(np.float32)
        b = rng.normal(0, 0.1, size=sizes[l + 1]).astype(np.float32)
        for prefix in ("q", "target"):
            tensors[f"{prefix}.{l}.weight"] = w
            tensors[f"{prefix}.{l}.bias"] = b
        n += w.size + b.size
    tensors["adam.m"] = np.zeros(n, dtype=np.float32)
    tensors["adam.v"] = np.zeros(n, dtype=np.float32)
    meta = {"format_version": 1, "scene": scene, "input_mode": input_mode, "sizes": sizes,
            "alpha": 0.5, "env_steps": 0, "updates": 0, "adam_t": 0, "seed": 0,
            "crate_version": shared_autonomy.__version__}
    save_file(tensors, str(path), metadata={"copilot": json.dumps(meta)})


def test_a_copilot_written_from_python_loads_into_the_rust_copilot(tmp_path):
    rng = np.random.default_rng(0)
    path = tmp_path / "copilot.safetensors"
    write_copilot(path, [14, 16, 6], rng)
    r = shared_autonomy.evaluate_copilot(str(path), "laggy", alpha=1.0, episodes=5, seed=3)
    assert r["episodes"] == 5 and len(r["outcomes"]) == 5
    # At alpha 1 the copilot never overrides: the laggy pilot's own rates, whatever the net.
    write_copilot(path, [14, 16, 6], np.random.default_rng(1))
    assert shared_autonomy.evaluate_copilot(str(path), "laggy", alpha=1.0, episodes=5, seed=3) == r
    # A file that does not fit is refused with the loader's message.
    write_copilot(path, [14, 16, 5], rng)
    with pytest.raises(ValueError, match="actions"):
        shared_autonomy.evaluate_copilot(str(path), "laggy", alpha=0.5, episodes=1)
    path.write_bytes(b"not safetensors")
    with pytest.raises(ValueError, match="safetensors|record"):
        shared_autonomy.evaluate_copilot(str(path), "laggy", alpha=0.5, episodes=1)


def test_the_shipped_optimal_pilot_as_a_copilot_rescues_the_laggy_pilot():
    # Its network sees the true pad, so as a copilot at alpha 0.3 it should land far more
    # often than the laggy pilot alone (0.1-0.3 in docs/results.md).
    shipped = str(ROOT / "assets/pilots/lander-optimal.safetensors")
    alone = shared_autonomy.evaluate_copilot(shipped, "laggy", alpha=1.0, episodes=40, seed=7)
    helped = shared_autonomy.evaluate_copilot(shipped, "laggy", alpha=0.3, episodes=40, seed=7)
    assert helped["success"] >= alone["success"] + 0.3, (alone, helped)


def test_the_authors_preset_asks_the_quadrotors_pilot_twice_a_step():
    env = gym.make("shared_autonomy/AssistedQuadrotor-v0", pilot="noisy", preset="authors")
    obs, info = env.reset(seed=4)
    differ = 0
    for _ in range(100):
        differ += int(np.argmax(obs[10:])) != info["pilot_action"]
        obs, _, term, trunc, info = env.step(info["pilot_action"])
        if term or trunc:
            obs, info = env.reset()
    assert differ > 5, "the one-hot and the shared action come from separate calls"
    same = gym.make("shared_autonomy/AssistedQuadrotor-v0", pilot="noisy")
    obs, info = same.reset(seed=4)
    assert int(np.argmax(obs[10:])) == info["pilot_action"]
