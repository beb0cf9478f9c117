"""Does standardising the actor's observations change what a clone does? (issue 21: "observation scales")

    python bench/bc_obs_standardise.py experiments/demos/grasp_and_place.hdf5 --mode standardise -- \
        --episodes 8 --epochs 10 --filter thesis --cfg bc.std=residual --seed 3

Runs ``dexteach bc`` (every option after ``--`` is its own) with the actor and critic MLPs led by a fixed layer
that maps each observation component to (x - mean) / max(std, floor), mean and std over the demo file's
observations. ``--mode raw`` runs the command unchanged (the control: its rows equal ``dexteach bc``'s). The
policy has no observation normaliser of its own (neither has Bi-DexHands' PPO); this measures whether one would
let the clone follow its demos, before building one into the actor. A diagnostic: the layer lives only in this
process, so nothing it trains can be saved or resumed.
"""

from __future__ import annotations

import argparse
import sys

import h5py
import numpy as np
import torch
from torch import nn

import dexteach.rl.actor_critic as actor_critic
from dexteach.cli import main as dexteach_main


class Standardise(nn.Module):
    """(x - mean) / std, fixed."""

    def __init__(self, mean: np.ndarray, std: np.ndarray):
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


def demo_stats(path: str, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean and floored std of every observation component over the file's episodes (PATH or PATH:0,2)."""
    file, _, picks = path.partition(":")
    with h5py.File(file, "r") as f:
        names = sorted((k for k in f if k.startswith("episode_")), key=lambda k: int(k.split("_")[1]))
        if picks:
            names = [names[int(i)] for i in picks.split(",")]
        obs = np.concatenate([f[k]["observations"][:] for k in names])
    return obs.mean(0), np.maximum(obs.std(0), floor)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("demos")
    parser.add_argument("--mode", choices=("raw", "standardise"), default="standardise")
    parser.add_argument("--floor", type=float, default=0.05, help="lower bound of each component's std")
    args, rest = parser.parse_known_args()
    rest = [a for a in rest if a != "--"]
    if args.mode == "standardise":
        mean, std = demo_stats(args.demos, args.floor)
        plain = actor_critic.mlp

        def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, activation: str) -> nn.Sequential:
            net = plain(in_dim, hidden, out_dim, activation)
            return nn.Sequential(Standardise(mean, std), *net) if in_dim == len(mean) else net

        actor_critic.mlp = mlp  # the orthogonal init touches only the Linear layers
    return dexteach_main(["bc", args.demos, *rest])


if __name__ == "__main__":
    sys.exit(main())
