"""The single-environment class behind every registered id: Gymnasium's API over
``_core.Env``, which steps the scene in Rust through the library's one episode step."""

import json
import os
from collections.abc import Mapping

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.error import InvalidAction
from gymnasium.utils import seeding

from . import _core


def _fps(scene):
    """The scene's frame rate, from the core's SceneSpec."""
    return _core.scene_timing(scene)[0]



def _scene_name(scene, preset):
    if preset not in ("paper", "authors"):
        raise ValueError(f"preset must be 'paper' or 'authors', not {preset!r}")
    if scene in ("lander", "quadrotor"):
        # The quadrotor's scene is the same under both; its pilots follow the preset.
        return f"{scene}-{preset}"
    if preset != "paper":
        raise ValueError(f"the {scene} scene has no {preset!r} preset")
    return scene


def _quiet_headless_vulkan():
    """Mesa's device-select Vulkan layer looks for a Wayland display to pick the GPU it
    shows, and where there is none (no valid ``XDG_RUNTIME_DIR``: a headless machine, a
    container) libwayland prints an error on stderr. Without a display there is nothing for
    it to match, so the layer is switched off (its own ``NODEVICE_SELECT``) before the first
    frame; a user's explicit setting stays."""
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if not (runtime and os.path.isdir(runtime)):
        os.environ.setdefault("NODEVICE_SELECT", "1")


def throttle(action):
    """A continuous lander's action as ``(main, lateral)`` floats, or InvalidAction."""
    try:
        a = np.asarray(action, dtype=np.float32)
    except (TypeError, ValueError):
        raise InvalidAction(f"action {action!r} is not a [main, lateral] throttle") from None
    if a.shape != (2,):
        raise InvalidAction(f"a throttle is [main, lateral], got shape {a.shape}")
    return float(a[0]), float(a[1])


def with_time_limit(options, time_limit):
    """Puts ``time_limit`` into the scene's options as its ``max_episode_steps``.
    gymnasium.make keeps its own max_episode_steps for its TimeLimit wrapper, outside the
    scene, which then cannot name the ending; time_limit reaches the scene, which ends the
    episode itself with outcome "timeout" (make_vec hands max_episode_steps to the scenes)."""
    if time_limit is not None:
        if options.get("max_episode_steps") not in (None, time_limit):
            raise ValueError("time_limit and max_episode_steps disagree")
        options["max_episode_steps"] = time_limit


class EpisodeSeed(int):
    """An episode's seed, as ``info["seed"]`` gives it: an ``int`` (``json.dumps`` and
    ``reset(seed=...)`` take it) of its own type. Unseeded episodes draw full 64-bit seeds,
    and Gymnasium's vector envs keep a plain ``int`` info in a C long array, which overflowed
    past 2**63 at the first such autoreset; a subclass of ``int`` is kept in an object array
    there instead."""

    __slots__ = ()

    def __repr__(self):
        return f"EpisodeSeed({int(self)})"


def core_seed(seed):
    """A seed as the core takes it (64 bits), after Gymnasium's own check: any
    non-negative integer Gymnasium accepts is accepted (128-bit ``SeedSequence().entropy``
    seeds are common), and one past 2**64 plays the episode of its low 64 bits, so it
    reproduces; a negative or non-integer seed gets Gymnasium's error."""
    if seed is None:
        return None
    if isinstance(seed, np.integer):
        seed = int(seed)
    seeding.np_random(seed)
    return seed & (2**64 - 1)


RESET_OPTIONS = ("pilot", "decoder")


def reset_options(options, assisted):
    """Gymnasium's ``reset(options=...)``: the assisted environments take ``pilot`` and
    ``decoder`` (from that episode on); Gymnasium's lander has none, nor have ours bare."""
    if options is not None and not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict, not {type(options).__name__}")
    options = dict(options or {})
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown or (options and not assisted):
        allowed = "pilot and decoder" if assisted else "none (a bare scene)"
        raise ValueError(f"reset options {sorted(options)}: this environment takes {allowed}")
    return options


class SharedAutonomyEnv(gymnasium.Env):
    """One scene, bare or with a simulated pilot inside (``pilot=...``).

    ``reset(seed=s)`` plays the episode the Rust core plays for seed ``s`` (bit for bit the
    trajectory the golden tests hash); later ``reset()`` calls draw from a stream seeded by
    ``s``. ``terminated`` is the task's end, ``truncated`` the time limit. ``info`` has the
    ``outcome``, the reward split (``reward_general``, ``reward_feedback``,
    ``reward_goal_shaping``), the hidden ``goal``, the episode ``seed`` and, assisted, the
    ``pilot_action``.

    ``continuous=True`` (the lander, bare) makes the action Gymnasium's ``[main, lateral]``
    throttle in [-1, 1], with its dead zones; ``gravity`` is Gymnasium's, in (-12, 0). The
    assisted environments take ``reset(options={"pilot": ..., "decoder": ...})`` to switch
    the pilot, or the decoder for one that shows as many values, from that episode on.

    Environments pickle and deep-copy: a copy is rebuilt from the same arguments and
    replays the running episode in the core, so it continues bit for bit as the original
    would (the seed stream included).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, scene="lander", preset="paper", pilot=None, decoder="raw", beta=3.0,
                 render_mode=None, render_size=(600, 400), time_limit=None, **options):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        with_time_limit(options, time_limit)
        # The core's name of the scene, which control sharing takes (`shared_action`).
        self.scene_name = _scene_name(scene, preset)
        self._core = _core.Env(self.scene_name, pilot, decoder, float(beta),
                               json.dumps(options))
        # The scene's time limit: its own, or the one given here.
        self.max_episode_steps = options.get("max_episode_steps") or _core.scene_timing(scene)[1]
        low, high = self._core.obs_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        # Gymnasium's LunarLander-v3 attribute, read by its heuristic controller.
        self.continuous = self._core.continuous
        self.action_space = (spaces.Box(-1.0, 1.0, (2,), dtype=np.float32) if self.continuous
                             else spaces.Discrete(self._core.n_actions))
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        self.metadata = {**self.metadata, "render_fps": _fps(scene)}
        self._seeded = False
        self._assisted = pilot is not None
        self._bind_step()

    def _bind_step(self):
        # The core's own step, without a Python frame in between: a discrete action is
        # checked (and refused as InvalidAction) in Rust. A subclass's own step is left to
        # run (binding over it once returned the base class's values silently).
        if not self.continuous and type(self).step is SharedAutonomyEnv.step:
            self.step = self._core.step

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("step", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind_step()

    def reset(self, *, seed=None, options=None):
        # Gymnasium seeds from plain ints (a numpy integer, or an info's EpisodeSeed).
        if isinstance(seed, (np.integer, int)) and not isinstance(seed, bool):
            seed = int(seed)
        switch = reset_options(options, self._assisted)
        core = core_seed(seed)
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            core = int(self.np_random.integers(2**63))
        out = self._core.reset(core, **switch)
        self._seeded = True
        return out

    def step(self, action):
        # Bound to the core's step in __init__ for discrete actions (see _bind_step).
        if self.continuous:
            return self._core.step_throttle(*throttle(action))
        return self._core.step(action)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        width, height = self.render_size
        _quiet_headless_vulkan()
        return self._core.render_rgb(width, height)
