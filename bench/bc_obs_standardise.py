"""Does standardising or masking the actor's observations change what a clone does? (issue 21: "observation
scales", "keyed on the wrong thing")

    python bench/bc_obs_standardise.py experiments/demos/grasp_and_place.hdf5 --mode standardise -- \
        --episodes 8 --epochs 10 --filter thesis --cfg bc.std=residual --seed 3
    python bench/bc_obs_standardise.py experiments/demos/grasp_and_place.hdf5 --mode mask \
        --blocks right/last_actions,left/last_actions -- --episodes 8 --epochs 10 --seed 3

Runs ``dexteach bc`` (every option after ``--`` is its own) with the actor and critic MLPs led by a fixed layer
that maps each observation component to (x - mean) / max(std, floor), mean and std over the demo file's
observations. ``--mode mask`` instead zeroes the named observation blocks (``BimanualTask.obs_slice`` names, e.g.
the last actions that let a clone copy its previous action: the "copycat" problem of behavioural cloning from
observation histories) in training and rollout. ``--mode raw`` runs the command unchanged (the control: its
rows equal ``dexteach bc``'s). The policy has no observation normaliser of its own (neither has Bi-DexHands'
PPO); this measures whether one, or a narrower actor input, would let the clone follow its demos, before
building either into the actor. A diagnostic: the layer lives only in this process, so nothing it trains can be
saved or resumed.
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


class Mask(nn.Module):
    """x with the given columns zeroed."""

    def __init__(self, width: int, columns: list[int]):
        super().__init__()
        keep = torch.ones(width)
        keep[columns] = 0.0
        self.register_buffer("keep", keep)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.keep


def block_columns(path: str, blocks: list[str]) -> tuple[int, list[int]]:
    """The observation width of the demo file's task and the columns of the named blocks."""
    from dexteach.demos.dataset import load_demos
    from dexteach.tasks import make_vec

    env = make_vec(load_demos(path.partition(":")[0]).task, 1)
    width = env.obs_plan.slices[-1].stop
    columns = [c for b in blocks for c in range(*env.obs_slice(b).indices(width))]
    return width, columns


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


def lead_with(layer, width: int) -> None:
    """Make every MLP whose input is `width` wide (actor and critic) start with a fresh ``layer()``."""
    plain = actor_critic.mlp

    def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, activation: str) -> nn.Sequential:
        net = plain(in_dim, hidden, out_dim, activation)
        return nn.Sequential(layer(), *net) if in_dim == width else net

    actor_critic.mlp = mlp  # the orthogonal init touches only the Linear layers


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("demos")
    parser.add_argument("--mode", choices=("raw", "standardise", "mask"), default="standardise")
    parser.add_argument("--blocks", default="right/last_actions,left/last_actions",
                        help="comma-separated observation blocks that --mode mask zeroes")
    parser.add_argument("--floor", type=float, default=0.05, help="lower bound of each component's std")
    args, rest = parser.parse_known_args()
    rest = [a for a in rest if a != "--"]
    if args.mode == "mask":
        try:
            width, columns = block_columns(args.demos, args.blocks.split(","))
        except KeyError as e:
            parser.error(str(e.args[0]))
        lead_with(lambda: Mask(width, columns), width)
    if args.mode == "standardise":
        mean, std = demo_stats(args.demos, args.floor)
        lead_with(lambda: Standardise(mean, std), len(mean))
    return dexteach_main(["bc", args.demos, *rest])


if __name__ == "__main__":
    sys.exit(main())
