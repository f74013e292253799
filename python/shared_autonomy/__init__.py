"""Gymnasium environments for model-free shared autonomy on the project's Rust core.

Importing the package registers these ids with Gymnasium:

- ``shared_autonomy/LunarLander-v0``: Gymnasium's LunarLander-v3 task (four actions, its
  reward and spaces) on the project's rapier2d physics; ``enable_wind``, ``wind_power`` and
  ``turbulence_power`` as in Gymnasium.
- ``shared_autonomy/LunarLanderPaper-v0``: the paper's lander task (random pad, six actions);
  ``preset="paper"`` or ``"authors"``. The pad is the pilot's secret: it is in
  ``info["goal"]`` only.
- ``shared_autonomy/Quadrotor-v0``: the quadrotor perching task; the target object's bearing
  is in ``info["goal"]`` only.
- ``shared_autonomy/AssistedLunarLander-v0`` and ``shared_autonomy/AssistedQuadrotor-v0``:
  the paper's copilot MDP, a simulated pilot inside (``pilot="laggy"``, ``"noisy"``,
  ``"none"``, ``"sensor"``, ``"optimal"``), observation ``[s; one-hot of the pilot's
  action]`` or a decoded goal (``decoder="bayes"`` or ``"lstm"``), action the executed
  one, reward general + feedback, and ``info["pilot_action"]`` for control sharing.

Each id also has a vector version through ``gymnasium.make_vec(id, num_envs,
vectorization_mode="vector_entry_point")``, stepping every scene in one call from Rust.

:func:`shared_action` (the paper's equation 3) and :func:`authors_cascade` share control as
the Rust copilot does; :class:`DiffusionCopilot` is the shipped diffusion copilot behind the
``diffusion`` and ``ida`` rules (``act`` for an action index, ``act_throttle`` for the
continuous lander); :func:`evaluate_copilot` plays a saved copilot with a simulated pilot.
"""

import gymnasium

from . import _core
from ._core import DiffusionCopilot, authors_cascade, evaluate_copilot, shared_action
from .envs import SharedAutonomyEnv
from .vector import SharedAutonomyVectorEnv

__version__ = _core.__version__

__all__ = [
    "DiffusionCopilot",
    "SharedAutonomyEnv",
    "SharedAutonomyVectorEnv",
    "authors_cascade",
    "evaluate_copilot",
    "shared_action",
    "IDS",
]

# id -> (scene, default keyword arguments, time limit); the limit is the core's
# (SceneSpec::max_steps), read through _core.scene_timing. It is the scene's own, not
# registered with Gymnasium: a registered limit puts a TimeLimit wrapper around every env
# `gymnasium.make` builds, which silently cut a longer `time_limit=` at it.
IDS = {
    env_id: (scene, kwargs, _core.scene_timing(scene)[1])
    for env_id, scene, kwargs in [
        ("shared_autonomy/LunarLander-v0", "gym-lander", {}),
        ("shared_autonomy/LunarLanderPaper-v0", "lander", {"preset": "paper"}),
        ("shared_autonomy/Quadrotor-v0", "quadrotor", {}),
        ("shared_autonomy/AssistedLunarLander-v0", "lander", {"preset": "paper", "pilot": "laggy"}),
        ("shared_autonomy/AssistedQuadrotor-v0", "quadrotor", {"pilot": "laggy"}),
    ]
}


def _register():
    for env_id, (scene, kwargs, limit) in IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="shared_autonomy.envs:SharedAutonomyEnv",
            vector_entry_point="shared_autonomy.vector:SharedAutonomyVectorEnv",
            kwargs={"scene": scene, **kwargs},
        )


_register()
