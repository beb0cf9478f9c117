"""``dexteach quickstart``: the whole pipeline on the embedded default, for a new user with only the package.

Synthetic imperfect demonstrations -> a `small` IBC-RL run on a real task -> an evaluation video and a
learning-curve plot, each stage through the same CLI commands a user would type (so the quickstart is also a
tour). Re-running it reuses the demos and resumes the run from its checkpoint.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from dexteach.errors import DexteachError


@dataclass
class QuickstartCmd:
    """Synthetic demos, a small IBC-RL training run, an evaluation video and a learning curve."""

    task: str = "open_scissors"
    """Task to learn (the shortest episodes: 150 steps)."""
    out: Path = Path("runs/quickstart")
    """Folder for everything the quickstart writes."""
    demos: int = 6
    """Number of synthetic demonstrations (the thesis used six)."""
    iterations: int = 1000
    """IBC-RL iterations (64 envs x 8 steps each); the default takes about 4 minutes on 2 CPU cores."""
    num_envs: int = 64
    """Parallel envs."""
    seed: int = 0
    """Seed of the demos and the run."""
    eval_episodes: int = 16
    """Episodes per evaluation."""
    progress: bool = True
    """Show progress bars."""

    def run(self) -> int:
        """Run the four stages; print where the results are."""
        from dexteach.cli import main

        out = self.out
        out.mkdir(parents=True, exist_ok=True)
        demos, run_dir = out / "demos.hdf5", out / f"{self.task}__ibc-rl__{self.seed}"
        video, curve = out / "eval.mp4", out / "learning_curve.png"
        t0 = time.perf_counter()

        def stage(i: int, what: str, argv: list[str]) -> None:
            print(f"\n[{i}/4] {what}\n      $ dexteach {' '.join(argv)}", flush=True)
            if main(argv) != 0:
                raise DexteachError(f"stage {i} ({what}) failed; see the message above")

        if demos.is_file():
            print(f"[1/4] reusing demonstrations in {demos}")
        else:
            stage(1, f"{self.demos} synthetic imperfect demonstrations of {self.task}",
                  ["demos", "synth", "--task", self.task, "--count", str(self.demos), "--seed", str(self.seed),
                   "--out", str(demos)])
        train = ["train", "--task", self.task, "--method", "ibc-rl", "--demos", str(demos), "--preset", "small",
                 "--iterations", str(self.iterations), "--num-envs", str(self.num_envs), "--seed", str(self.seed),
                 "--on-missing-demos", "continue", "--filter", "thesis", "--out", str(run_dir)]
        if (run_dir / "checkpoint.pt").is_file():
            train = ["train", "--resume", str(run_dir), "--iterations", str(self.iterations)]
        if not self.progress:
            train.append("--no-progress")
        stage(2, "IBC-RL training (small preset)", train)
        stage(3, "evaluation of the trained policy's mean action",
              ["eval", str(run_dir), "--episodes", str(self.eval_episodes)])
        stage(3, "evaluation sampling actions as in training, with a video",
              ["eval", str(run_dir), "--episodes", str(self.eval_episodes), "--no-deterministic", "--video",
               str(video)])
        stage(4, "learning curve", ["plot", str(run_dir), "--out", str(curve)])
        events = []
        for line in (run_dir / "metrics.jsonl").read_text().splitlines():
            events += [e for e in json.loads(line).get("events", []) if e.get("event") != "thresholds"]
        print(f"\nquickstart done in {time.perf_counter() - t0:.0f} s. Results in {out.resolve()}:")
        print(f"  demonstrations  {demos}\n  run dir         {run_dir}  (metrics.jsonl, TensorBoard tb/, "
              f"checkpoint.pt)\n  video           {video}\n  learning curve  {curve}")
        print(f"  schedule events: {len(events)} (" + ", ".join(sorted({e['event'] for e in events})) + ")")
        return 0
