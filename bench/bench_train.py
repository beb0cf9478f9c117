"""Train-loop throughput against its two floors, one JSON line per preset.

Floors, measured in the same run on the same number of envs and steps: (1) the env stepped with random actions,
(2) a bare PPO update of the same batch size. Target: seconds per iteration <= 1.15 x (env floor + update floor).

    python bench/bench_train.py --task toy --preset small thesis --iterations 5
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from dexteach.commands.train import make_env
from dexteach.rl import PPO, PRESETS, ActorCritic, Trainer


def _env_floor(task: str, num_envs: int, steps: int, seed: int) -> float:
    env = make_env(task, num_envs, seed=seed)
    env.reset()
    actions = torch.empty(num_envs, env.action_dim, device=env.device)
    t0 = time.perf_counter()
    with torch.inference_mode():
        for _ in range(steps):
            env.step(actions.uniform_(-1.0, 1.0))
    return time.perf_counter() - t0


def _update_floor(cfg, obs_dim: int, action_dim: int, num_envs: int, iterations: int) -> float:
    policy = ActorCritic(obs_dim, action_dim, cfg.policy, cfg.ppo.squared_std)
    ppo = PPO(policy, cfg.ppo, num_envs)
    total = 0.0
    for _ in range(iterations):
        with torch.inference_mode():
            for _ in range(cfg.ppo.num_steps):
                obs = torch.randn(num_envs, obs_dim)
                ppo.act(obs)
                no = torch.zeros(num_envs, dtype=torch.bool)
                ppo.process_env_step(torch.randn(num_envs), no, no, obs)
            ppo.compute_returns(torch.randn(num_envs, obs_dim))
        t0 = time.perf_counter()
        ppo.update()
        total += time.perf_counter() - t0
    return total


def bench(task: str, preset: str, iterations: int, num_envs: int | None, seed: int) -> dict:
    cfg = PRESETS[preset]()
    cfg.task, cfg.method, cfg.seed = task, "ppo", seed
    cfg.log.progress = cfg.log.tensorboard = False
    if num_envs:
        cfg.num_envs = num_envs
    env = make_env(task, cfg.num_envs, seed=seed)
    trainer = Trainer(cfg, env)
    trainer.iterate()  # warm-up
    t0 = time.perf_counter()
    for _ in range(iterations):
        trainer.iterate()
    loop = time.perf_counter() - t0
    steps = iterations * cfg.ppo.num_steps * cfg.num_envs
    env_s = _env_floor(task, cfg.num_envs, iterations * cfg.ppo.num_steps, seed)
    upd_s = _update_floor(cfg, env.obs_dim, env.action_dim, cfg.num_envs, iterations)
    return {
        "task": task,
        "preset": preset,
        "num_envs": cfg.num_envs,
        "iterations": iterations,
        "threads": torch.get_num_threads(),
        "iter_per_s": iterations / loop,
        "env_steps_per_s": steps / loop,
        "s_per_iter": loop / iterations,
        "env_floor_s_per_iter": env_s / iterations,
        "update_floor_s_per_iter": upd_s / iterations,
        "ratio_to_floors": loop / (env_s + upd_s),
        "target_ratio": 1.15,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="toy")
    p.add_argument("--preset", nargs="+", default=["small", "thesis"], choices=sorted(PRESETS))
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    for preset in a.preset:
        print(json.dumps(bench(a.task, preset, a.iterations, a.num_envs, a.seed)), flush=True)


if __name__ == "__main__":
    main()
