"""The vector environment: N scenes stepped in one call from Rust on worker threads, with the
GIL released, and Gymnasium's next-step autoreset."""

import json

import numpy as np
from gymnasium import spaces
from gymnasium.error import InvalidAction
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core
from .envs import (_fps, _quiet_headless_vulkan, _scene_name, core_seed, reset_options,
                   with_time_limit)


class SharedAutonomyVectorEnv(VectorEnv):
    """``num_envs`` copies of one scene, with Gymnasium's ``autoreset_mode`` ``NEXT_STEP``
    (the default) or ``SAME_STEP`` (the step that ends an episode returns the next one's first
    observation, the last one in ``infos["final_obs"]``, masked by ``infos["_final_obs"]``). ``reset(seed=s)`` seeds environment ``i`` with
    ``s + i``, ``reset(seed=[s0, s1, ...])`` each with its own (``None``: the next of its
    stream); an environment whose episode ended is reset by the next ``step`` (its action
    ignored, reward 0, neither flag set; ``infos["reset"]`` marks it). ``threads`` worker
    threads share the environments (results are identical for any count). It pickles and
    deep-copies as the single environment does. With ``render_mode="rgb_array"``,
    ``render()`` draws every scene. ``continuous=True`` takes ``(num_envs, 2)`` throttles;
    ``reset(options={"pilot": ..., "decoder": ...})`` switches every assisted scene's.

    ``infos`` has the single environment's keys, each an array over the environments with its
    ``_key`` mask, the keys and masks of Gymnasium's ``SyncVectorEnv`` over the same id:
    ``goal`` (``(num_envs, goal_dim)``), ``seed``, ``steps``, ``outcome`` (``None`` where the
    episode runs on; which ended is ``terminations | truncations``), the reward's parts
    (not in a next-step autoreset's info, which is the reset's), ``pilot_action`` where there
    is a pilot, and, ours alone, ``reset``."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}

    def __init__(self, num_envs, scene="lander", preset="paper", pilot=None, decoder="raw",
                 beta=3.0, threads=2, render_mode=None, render_size=(600, 400),
                 autoreset_mode=AutoresetMode.NEXT_STEP, time_limit=None, **options):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        with_time_limit(options, time_limit)
        mode = AutoresetMode(autoreset_mode)
        # The core's name of the scene, which control sharing takes (`shared_action`).
        self.scene_name = _scene_name(scene, preset)
        self._core = _core.VectorEnv(int(num_envs), int(threads), self.scene_name,
                                     pilot, decoder, float(beta), json.dumps(options), mode.value)
        self.num_envs = self._core.num_envs
        low, high = self._core.obs_bounds()
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.continuous = self._core.continuous
        self.single_action_space = (
            spaces.Box(-1.0, 1.0, (2,), dtype=np.float32) if self.continuous
            else spaces.Discrete(self._core.n_actions))
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self.metadata, "render_fps": _fps(scene), "autoreset_mode": mode}
        self._seeded = False
        self._assisted = pilot is not None

    def reset(self, *, seed=None, options=None):
        switch = reset_options(options, self._assisted)
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = [core_seed(s) for s in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
            if not self._seeded:
                # A first reset's missing seeds come from this env's own generator.
                super().reset(seed=next((s for s in seeds if s is not None), None))
                seeds = [int(self.np_random.integers(2**63)) if s is None else s for s in seeds]
            out = self._core.reset(None, seeds, **switch)
            self._seeded = True
            return out
        core = core_seed(seed)
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            core = int(self.np_random.integers(2**62))
        out = self._core.reset(core, **switch)
        self._seeded = True
        return out

    def render(self):
        """One ``[height, width, 3]`` frame per scene, in order (Gymnasium's vector
        ``render``), or ``None`` without ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array":
            return None
        _quiet_headless_vulkan()
        return tuple(self._core.render_rgb(*self.render_size))

    def step(self, actions):
        if self.continuous:
            a = np.asarray(actions, dtype=np.float32)
            if a.shape != (self.num_envs, 2):
                raise InvalidAction(
                    f"throttles of shape {a.shape}: expected ({self.num_envs}, 2)")
            return self._core.step_throttles(a)
        a = np.asarray(actions)
        if a.dtype.kind not in "iu":
            raise InvalidAction(f"actions must be integers, got dtype {a.dtype}")
        # A transposed or wrongly batched policy output was reshaped and drove the wrong
        # environments: only one action per environment is taken.
        if a.shape != (self.num_envs,):
            raise InvalidAction(f"actions of shape {a.shape}: expected ({self.num_envs},)")
        return self._core.step(a.astype(np.int64, copy=False))
