"""The examples run as a researcher would start them (briefly), so a working start stays one."""

import json
import math
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_the_cleanrl_style_dqn_runs_through_gymnasium_1x_autoresets(tmp_path):
    """CleanRL's own dqn.py stops at the first truncation on Gymnasium 1.x (it reads
    infos["final_observation"]); this one stores every real transition and skips exactly
    the autoreset steps, then flies the network with control sharing."""
    summary = tmp_path / "summary.json"
    steps, envs = 4000, 4
    subprocess.run(
        [sys.executable, str(EXAMPLES / "dqn_copilot.py"), "--total-timesteps", str(steps),
         "--num-envs", str(envs), "--learning-starts", "800", "--eval-episodes", "2",
         "--summary", str(summary)],
        check=True, timeout=300, capture_output=True)
    s = json.loads(summary.read_text())
    assert s["episodes"] > envs, "no autoreset was exercised"
    # Every step of every environment is a transition or an autoreset step, and an
    # autoreset follows each ended episode but those that ended on the last step.
    assert s["stored_transitions"] + s["autoreset_steps_skipped"] == steps
    assert s["episodes"] - envs <= s["autoreset_steps_skipped"] <= s["episodes"]
    assert s["updates"] > 0 and math.isfinite(s["last_loss"])
    shared = s["shared_control"]
    assert shared["episodes"] == 2 and 0 <= shared["success"] <= 1 and 0 <= shared["crash"] <= 1
