"""``dexteach experiment run | status | report``: grids of training runs from a spec (docs/experiments.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import tyro

from dexteach.errors import DexteachError


@dataclass
class ExperimentRunCmd:
    """Run (or resume) every trial of an experiment spec with Ray; finished trials are skipped."""

    spec: tyro.conf.Positional[Path]
    """The spec (TOML), e.g. experiments/fig6.toml."""
    out: Path | None = None
    """Experiment dir (default results/<spec name>-<preset>); trials go to OUT/<task>/<group>/seed<k>/."""
    address: str | None = None
    """Ray cluster address (e.g. ray://head:10001 or auto); default: a local Ray with this machine's cores."""
    max_parallel: int | None = None
    """At most this many trials at once (default: as many as Ray can place)."""
    preset: Literal["small", "thesis"] | None = None
    """Override the spec's preset; its [by_preset.<preset>] table sets the budgets."""
    only: list[str] = field(default_factory=list)
    """Run only some trials, e.g. method=ibc-rl seed=0,1 (keys: task, method, group (an arm's name in the spec),
    seed; filters combine); the others are left as they are and a later run without --only does them."""

    def run(self) -> int:
        """Validate the spec, run the prepare steps, run the trials; exit 1 if any trial failed."""
        from dexteach.experiments.runner import run_experiment
        from dexteach.experiments.spec import load_spec

        if self.max_parallel is not None and self.max_parallel < 1:
            raise DexteachError("--max-parallel must be >= 1")
        spec = load_spec(self.spec, self.preset)
        out = self.out or Path("results") / f"{spec.name}-{spec.preset}"
        return run_experiment(spec, out, self.address, self.max_parallel, only=self.only)


@dataclass
class ExperimentStatusCmd:
    """Print the trials of an experiment dir: state, iteration, last normalised return, success."""

    experiment_dir: tyro.conf.Positional[Path]
    """Experiment dir written by `dexteach experiment run`."""

    def run(self) -> int:
        """Read the files and print the table."""
        from dexteach.experiments.status import format_status, status_rows

        print(format_status(status_rows(self.experiment_dir)))
        return 0


@dataclass
class ExperimentReportCmd:
    """Write the figure(s) and report.md of an experiment dir (numbers from the trials' metrics only)."""

    experiment_dir: tyro.conf.Positional[Path]
    """Experiment dir written by `dexteach experiment run`."""
    out: Path | None = None
    """Where to write the report (default EXPERIMENT_DIR/report/)."""

    def run(self) -> int:
        """Write the figures and the markdown report; print their paths."""
        from dexteach.experiments.report import write_report

        for path in write_report(self.experiment_dir, self.out or self.experiment_dir / "report"):
            print(path)
        return 0
