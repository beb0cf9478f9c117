"""Does a smaller std on the finger-joint dims keep a clone's success in its sampled policy? (issue 21)

    python bench/bc_joint_std.py FILE.hdf5:0,3,6 --scale 0.25 -- --episodes 16 --epochs 10 --filter thesis \
        --cfg bc.std=residual --seed 1

Runs ``dexteach bc`` (every option after ``--`` is its own) with one change: after each BC phase that sets the
std from the clone's residual (``bc.std=residual``), the std of the 40 joint-target columns of the action
(`dexteach.sim.actions.joint_columns`) is multiplied by ``--scale``, below ``bc.std_min`` if need be; the base
force and torque dims keep the residual's. Why: on grasp-and-place a clone whose mean policy succeeds loses it
when sampled, and in diagnostic rollouts the noise on the finger dims alone did that (docs/results/bc/README.md,
"Sensing noise like a tracker's"). ``--scale 1`` runs the command unchanged (the control: its rows equal
``dexteach bc``'s). A diagnostic: the change lives only in this process, so nothing it trains is saved. The
shipped option ``bc.std_scale`` scales every dim's residual instead; on the cup and grasp-and-place it did as
well as this script's joint-only scale (docs/results/bc/README.md, "Fifteen clone seeds").
"""

from __future__ import annotations

import argparse
import sys

import torch

import dexteach.rl.bc as bc
from dexteach.cli import main as dexteach_main
from dexteach.sim.actions import joint_columns


def patch(scale: float) -> None:
    """Make every `BehaviourCloning.fit` with std='residual' scale the joint dims' std by ``scale`` afterwards."""
    fit = bc.BehaviourCloning.fit
    columns = torch.as_tensor(joint_columns())

    def scaled_fit(self, obs, actions, epochs):
        out = fit(self, obs, actions, epochs)
        if self.cfg.std == "residual" and "std_after" in out:
            std = self.policy.std().detach().clone()
            std[columns.to(std.device)] *= scale
            self.policy.set_std(std)
            out["std_after"] = float(std.mean())
        return out

    bc.BehaviourCloning.fit = scaled_fit


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ours, rest = (argv[:argv.index("--")], argv[argv.index("--") + 1:]) if "--" in argv else (argv, [])
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("demos", help="demo file, FILE or FILE:0,3,6 (as dexteach bc takes it)")
    p.add_argument("--scale", type=float, default=0.25, help="factor on the joint dims' residual std (> 0)")
    args = p.parse_args(ours)
    if not args.scale > 0:
        print(f"bc_joint_std: --scale must be > 0, got {args.scale}", file=sys.stderr)
        return 2
    if args.scale != 1.0:
        patch(args.scale)
    return dexteach_main(["bc", args.demos, *rest])


if __name__ == "__main__":
    raise SystemExit(main())
