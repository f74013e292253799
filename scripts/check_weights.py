"""Loads a copilot saved by `sa train-copilot --save PATH` into PyTorch and checks that it
gives the same Q values as `sa copilot-q` for a random input.

Usage: python scripts/check_weights.py PATH [--sa target/release/sa] [--scene lander]
Needs torch and safetensors (pip install torch safetensors).
"""

import argparse
import json
import subprocess
import sys

import torch
from safetensors.torch import load_file


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("path")
    ap.add_argument("--sa", default="target/release/sa")
    ap.add_argument("--scene", default="lander")
    args = ap.parse_args()

    meta = json.load(open(args.path + ".json"))
    tensors = load_file(args.path + ".safetensors")
    sizes = meta["sizes"]
    layers = []
    for l in range(len(sizes) - 1):
        lin = torch.nn.Linear(sizes[l], sizes[l + 1])
        lin.weight.data = tensors[f"q.{l}.weight"]
        lin.bias.data = tensors[f"q.{l}.bias"]
        layers.append(lin)
        if l + 1 < len(sizes) - 1:
            layers.append(torch.nn.ReLU())
    net = torch.nn.Sequential(*layers)

    torch.manual_seed(0)
    x = torch.rand(sizes[0]) * 2 - 1
    ours = json.loads(subprocess.run(
        [args.sa, "copilot-q", "--weights", args.path, "--scene", args.scene,
         "--input=" + ",".join(f"{v:.9g}" for v in x.tolist())],
        check=True, capture_output=True, text=True).stdout)
    theirs = net(x).tolist()
    err = max(abs(a - b) for a, b in zip(ours, theirs))
    print(f"PyTorch {[round(v, 6) for v in theirs]}")
    print(f"sa      {[round(v, 6) for v in ours]}")
    print(f"max difference {err:.2e}")
    return 0 if err < 1e-4 else 1


if __name__ == "__main__":
    sys.exit(main())
