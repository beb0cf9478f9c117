"""How far a trained policy's mean action lies beyond the env's [-1, 1] action box.

    python bench/action_saturation.py docs/results/fig6-small-default/open_scissors/*/seed*

For each run dir: roll its checkpoint's mean policy (actions clamped to [-1, 1], as the env clamps them) for
``--steps`` steps in ``--envs`` fresh envs of the run's task and task config, and print the share of action
components whose *unclamped* mean is beyond +-1 and the mean |mean action|. A Gaussian policy whose samples the
env clips gets no gradient that pulls a mean back from beyond the bound, so a mean that drifts out stays out and
the policy turns bang-bang; this measures how far that went. A diagnostic, not a benchmark: no timings.
"""

import argparse
import json
import sys
from pathlib import Path

import torch

from dexteach.errors import DexteachError
from dexteach.rl.run import load_policy, load_run
from dexteach.tasks import make_vec


def saturation(run_dir: Path, envs: int, steps: int, seed: int) -> dict:
    """Share of mean-action components beyond +-1 and the mean |mean action| over a mean-policy rollout."""
    cfg, run = load_run(run_dir)
    env = make_vec(run["task"], envs, seed=seed, **run.get("task_config", {}))
    policy, state = load_policy(run_dir, cfg, env.obs_dim, env.action_dim)
    obs, beyond, mag = env.reset(), 0.0, 0.0
    with torch.inference_mode():
        for _ in range(steps):
            mean = policy.mean(obs)
            beyond += (mean.abs() > 1).float().mean().item()
            mag += mean.abs().mean().item()
            obs, *_ = env.step(mean.clamp(-1, 1))
    return {"run": str(run_dir), "method": cfg.method, "iteration": state.get("iteration"),
            "share_beyond_1": beyond / steps, "mean_abs_mean": mag / steps}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=150)
    p.add_argument("--seed", type=int, default=5)
    args = p.parse_args()
    torch.set_num_threads(1)
    print("| run | method | iteration | share of mean components beyond +-1 | mean abs(mean action) |")
    print("|---|---|---|---|---|")
    for run_dir in args.runs:
        try:
            r = saturation(run_dir, args.envs, args.steps, args.seed)
        except DexteachError as exc:  # not a run dir, no checkpoint, a corrupt file: one line, exit 1
            sys.exit(f"action_saturation: {exc}")
        print(f"| {r['run']} | {r['method']} | {r['iteration']} | {r['share_beyond_1']:.3f} | "
              f"{r['mean_abs_mean']:.2f} |", flush=True)
        print(json.dumps(r), file=sys.stderr)


if __name__ == "__main__":
    main()
