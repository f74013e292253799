"""The package's vector env's infos against Gymnasium's SyncVectorEnv over the same id. It
dropped `goal`, `seed` and `steps` (so `infos["goal"]` raised KeyError here and worked
there), had no `outcome` after a reset, gave the bare lander a meaningless `pilot_action` of
-1, marked `_outcome` only where an episode ended (SyncVectorEnv: every environment, `None`
where it runs on), kept the reward's parts on a next-step autoreset (whose info is the
reset's) and `final_info` on a same-step step where nothing ended. Every key and every mask
is now SyncVectorEnv's."""
import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import shared_autonomy  # noqa: F401  (registers the ids)

CASES = [("shared_autonomy/LunarLander-v0", {}),
         ("shared_autonomy/AssistedLunarLander-v0", {"pilot": "laggy"})]
OURS_ONLY = {"reset", "_reset"}


def same_keys_and_masks(ours, sync, when):
    """Every key of SyncVectorEnv's infos (and of their final_info) with its mask, no other
    (but ours alone), and the outcome's values."""
    assert set(ours) - OURS_ONLY == set(sync), (when, set(ours) ^ set(sync))
    for k in sync:
        if k.startswith("_"):
            np.testing.assert_array_equal(ours[k], sync[k], err_msg=f"{k} at {when}")
    if "final_info" in sync:
        same_keys_and_masks(ours["final_info"], sync["final_info"], f"{when}, final_info")
    assert list(ours["outcome"]) == list(sync["outcome"]), when


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("env_id,kwargs", CASES)
def test_vector_infos_have_the_sync_vector_envs_keys(env_id, kwargs, mode):
    n, limit = 3, 5
    ours = gymnasium.make_vec(env_id, n, vectorization_mode="vector_entry_point",
                              autoreset_mode=mode, max_episode_steps=limit, **kwargs)
    # time_limit reaches the scene (outcome "timeout"), as make_vec's max_episode_steps does.
    sync = SyncVectorEnv([lambda: gymnasium.make(env_id, time_limit=limit, **kwargs)
                          for _ in range(n)], autoreset_mode=mode)
    _, oi = ours.reset(seed=5)
    _, si = sync.reset(seed=5)
    assert set(oi) - OURS_ONLY == set(si)
    same_keys_and_masks(oi, si, "reset")
    np.testing.assert_array_equal(oi["seed"], si["seed"])
    np.testing.assert_array_equal(oi["goal"], np.array([list(g) for g in si["goal"]]))
    for t in range(3 * limit):
        actions = np.zeros(n, dtype=np.int64)
        _, _, _, _, oi = ours.step(actions)
        _, _, _, _, si = sync.step(actions)
        assert set(si) <= set(oi), (t, set(si) - set(oi))
        same_keys_and_masks(oi, si, t)
        for k in ("goal", "seed", "steps"):
            assert oi[f"_{k}"].all(), (t, k)
            ours_k = oi[k]
            sync_k = np.array([list(g) for g in si[k]]) if k == "goal" else si[k]
            np.testing.assert_array_equal(ours_k, sync_k, err_msg=f"{k} at step {t}")
        if "final_info" in si:
            assert set(si["final_info"]) <= set(oi["final_info"]), t
            for k in ("goal", "seed", "steps"):
                mask = si["final_info"][f"_{k}"]
                np.testing.assert_array_equal(oi["final_info"][f"_{k}"], mask)
                theirs = si["final_info"][k][mask]
                if k == "goal":
                    theirs = np.array([list(g) for g in theirs])
                np.testing.assert_array_equal(oi["final_info"][k][mask], theirs)
        if not kwargs:
            assert "pilot_action" not in oi, "a bare scene has no pilot"
    ours.close()
    sync.close()
