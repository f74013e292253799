"""Stable-Baselines3 over the package: a ``VecEnv`` that steps every scene in one call from
Rust, and control sharing for an SB3 DQN.

Import it where SB3 is installed (``import shared_autonomy.sb3``); the package itself does
not need SB3.

- :class:`SB3VecEnv` is SB3's ``VecEnv`` over :class:`~shared_autonomy.SharedAutonomyVectorEnv`.
  SB3 resets an ended episode in the step that ended it, which is Gymnasium's ``SAME_STEP``
  autoreset, so the vector environment runs in that mode: the ended episode's last
  observation is in ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` marks
  a time limit, and the other keys are the single environment's (``outcome``, the reward
  split, ``pilot_action`` where there is a pilot). ``seed(s)`` seeds scene ``i`` with
  ``s + i``, as SB3's ``DummyVecEnv`` does, and the episodes are those of
  ``DummyVecEnv([lambda: gymnasium.make(env_id)] * n)`` for the same seed, step for step.
- :func:`make_vec_env` is that, wrapped in SB3's ``VecMonitor`` so that SB3 logs episode
  returns and lengths.
- :class:`SharedControl` shares an SB3 DQN's greedy choice with the pilot's action, as the
  Rust copilot shares (the paper's equation 3, or the authors' cascade).
"""

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from ._core import authors_cascade, shared_action
from .vector import SharedAutonomyVectorEnv

# SharedAutonomyVectorEnv's info keys that SB3 sees per environment, each masked by "_key".
_INFO_KEYS = ("outcome", "reward_general", "reward_feedback", "reward_goal_shaping",
              "pilot_action")


class SB3VecEnv(VecEnv):
    """SB3's ``VecEnv`` over the package's vector environment for a registered id (see the
    module notes). ``kwargs`` are the id's own (``pilot``, ``decoder``, ``continuous``,
    ``render_mode``...); ``threads`` step the scenes."""

    def __init__(self, env_id, num_envs, threads=2, **kwargs):
        spec = gymnasium.spec(env_id)
        if not spec.id.startswith("shared_autonomy/"):
            raise ValueError(f"{env_id!r} is not one of the package's ids")
        self.venv = SharedAutonomyVectorEnv(
            num_envs, threads=threads, autoreset_mode=AutoresetMode.SAME_STEP,
            **{**spec.kwargs, **kwargs})
        self.scene_name = self.venv.scene_name
        self._actions = None
        super().__init__(num_envs, self.venv.single_observation_space,
                         self.venv.single_action_space)

    def reset(self):
        seeds = self._seeds
        if all(s is None for s in seeds):
            seeds = None
        options = self._options[0]
        if any(o != options for o in self._options):
            raise ValueError("the scenes share one set of reset options (pilot, decoder)")
        obs, infos = self.venv.reset(seed=seeds, options=options or None)
        self.reset_infos = self._split(infos)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        dones = terminated | truncated
        per_env = self._split(infos)
        if dones.any():
            # SB3's info for an ended episode is its last step's; the new episode's first
            # state goes to reset_infos, as DummyVecEnv has them.
            last = self._split(infos["final_info"])
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = per_env[i]
                per_env[i] = last[i]
                per_env[i]["terminal_observation"] = infos["final_obs"][i].copy()
        for i, info in enumerate(per_env):
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.copy(), dones, per_env

    def _split(self, infos):
        """Gymnasium's vector infos (arrays with ``_key`` masks) as one dict per scene."""
        out = [{} for _ in range(self.num_envs)]
        for key in _INFO_KEYS:
            if key not in infos:
                continue
            values, mask = infos[key], infos["_" + key]
            for i in np.flatnonzero(mask):
                v = values[i]
                out[i][key] = v.item() if isinstance(v, np.generic) else v
        return out

    def close(self):
        self.venv.close()

    def get_images(self):
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    def _all(self, indices, what):
        chosen = list(self._get_indices(indices))
        if sorted(chosen) != list(range(self.num_envs)):
            raise ValueError(
                f"{what} applies to every scene at once: the scenes live in one Rust vector "
                "environment")
        return chosen

    def get_attr(self, attr_name, indices=None):
        # The scenes are one environment's, so each has the vector environment's attribute.
        return [getattr(self.venv, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name, value, indices=None):
        self._all(indices, "set_attr")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        chosen = self._all(indices, "env_method")
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * len(chosen)

    def env_is_wrapped(self, wrapper_class, indices=None):
        # No Gymnasium wrapper sits between SB3 and the scenes.
        return [False] * len(list(self._get_indices(indices)))


def make_vec_env(env_id, num_envs, threads=2, monitor=True, **kwargs):
    """:class:`SB3VecEnv`, in SB3's ``VecMonitor`` unless ``monitor=False``."""
    env = SB3VecEnv(env_id, num_envs, threads=threads, **kwargs)
    return VecMonitor(env) if monitor else env


class SharedControl:
    """An SB3 DQN, trained on an assisted environment's observation ``[s; pilot input]``,
    acting with the pilot rather than instead of it: among the actions whose Q value is good
    enough at tolerance ``alpha`` it takes the one most like the pilot's (``rule="equation3"``,
    the paper's equation 3), or keeps the pilot's action dimension by dimension
    (``rule="cascade"``, the authors' code). ``alpha=1`` executes the pilot's action,
    ``alpha=0`` the DQN's greedy one. ``scene`` is the core's name for the scene, e.g. an
    environment's ``unwrapped.scene_name``."""

    def __init__(self, model, alpha, scene="lander-paper", rule="equation3"):
        if rule not in ("equation3", "cascade"):
            raise ValueError(f"rule must be 'equation3' or 'cascade', not {rule!r}")
        if not 0.0 <= float(alpha) <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {alpha}")
        self.model, self.alpha, self.scene, self.rule = model, float(alpha), scene, rule

    def q_values(self, obs):
        """The DQN's Q values for a batch of observations, ``(n, n_actions)`` float32."""
        import torch

        with torch.no_grad():
            tensor, _ = self.model.policy.obs_to_tensor(np.asarray(obs, np.float32))
            return self.model.q_net(tensor).cpu().numpy().astype(np.float32)

    def predict(self, obs, pilot_action):
        """The executed action for one observation and the pilot's action, or an array of
        them for a batch of each."""
        obs = np.asarray(obs, np.float32)
        single = obs.ndim == 1
        pilots = np.atleast_1d(np.asarray(pilot_action))
        q = self.q_values(obs.reshape(-1, obs.shape[-1]))
        if len(pilots) != len(q):
            raise ValueError(f"{len(pilots)} pilot actions for {len(q)} observations")
        share = shared_action if self.rule == "equation3" else authors_cascade
        actions = np.array([share(row.tolist(), int(p), self.alpha, self.scene)
                            for row, p in zip(q, pilots)])
        return int(actions[0]) if single else actions
