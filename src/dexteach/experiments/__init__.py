"""Experiments: the thesis's figures as specs (TOML), run as grids of ``dexteach train`` trials with Ray.

`spec` parses and checks a spec, `trial` runs one trial and reads its state from files, `runner` schedules the
trials on Ray (an optional extra: this package imports without it), `status` and `report` read the results.
"""

from dexteach.experiments.spec import Spec, Trial, load_spec

__all__ = ["Spec", "Trial", "load_spec"]
