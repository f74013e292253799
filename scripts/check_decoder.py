"""Loads a goal decoder saved by `sa train-goal-decoder --save PATH` into PyTorch's nn.LSTM and
nn.Linear and checks that it gives the Rust network's outputs over a random sequence.

Usage: python scripts/check_decoder.py PATH [--scene lander] [--steps 50]
Needs torch, safetensors and the package (pip install torch safetensors ./python).
"""

import argparse
import json
import sys

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import load_file

import shared_autonomy._core as core


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("path")
    ap.add_argument("--scene", default="lander")
    ap.add_argument("--steps", type=int, default=50)
    args = ap.parse_args()

    body = args.path + ".safetensors"
    with safe_open(body, "pt") as f:
        meta = json.loads(f.metadata()["goal_decoder"])
    tensors = load_file(body)
    lstm = torch.nn.LSTM(meta["input"], meta["hidden"], batch_first=True)
    head = torch.nn.Linear(meta["hidden"], meta["output"])
    lstm.load_state_dict({k[len("lstm."):]: v for k, v in tensors.items() if k.startswith("lstm.")})
    head.load_state_dict({k[len("head."):]: v for k, v in tensors.items() if k.startswith("head.")})

    x = np.random.default_rng(0).uniform(-1, 1, size=(args.steps, meta["input"])).astype(np.float32)
    with torch.no_grad():
        h, _ = lstm(torch.from_numpy(x).unsqueeze(0))
        theirs = head(h).squeeze(0).numpy()
    ours = core.goal_decoder_outputs(body, x, args.scene)
    err = float(np.abs(ours - theirs).max())
    print(f"{meta['scene']} decoder, {meta['input']}-{meta['hidden']}-{meta['output']}, {args.steps} steps")
    print(f"PyTorch last step {theirs[-1].round(6).tolist()}")
    print(f"Rust    last step {ours[-1].round(6).tolist()}")
    print(f"max difference over the sequence {err:.2e}")
    return 0 if err < 1e-4 else 1


if __name__ == "__main__":
    sys.exit(main())
