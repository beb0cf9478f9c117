"""Training progress: the bar starts after the start-up BC; off a terminal, plain lines without carriage returns."""

from __future__ import annotations

import io
import sys

from dexteach.rl import Trainer, toy_demos
from dexteach.rl.progress import Progress
from dexteach.rl.toy import ToyVecEnv


class _FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _trainer(cfg_factory, method: str) -> Trainer:
    cfg = cfg_factory(method, num_envs=8)
    cfg.log.progress = True
    cfg.bc.epochs = 2
    env = ToyVecEnv(cfg.num_envs, seed=0)
    return Trainer(cfg, env, demos=None if method == "ppo" else toy_demos(3))


def test_off_a_terminal_plain_lines_only(cfg_factory, capsys):
    _trainer(cfg_factory, "ibc-rl").train(3)
    err = capsys.readouterr().err
    assert "\r" not in err
    assert err.strip().splitlines()[-1].startswith("train: iteration 3/3 (100%), steps_s ")


def test_on_a_terminal_the_bar_starts_after_bc(cfg_factory, monkeypatch):
    term = _FakeTerminal()
    monkeypatch.setattr(sys, "stderr", term)
    _trainer(cfg_factory, "ibc-rl").train(3)
    text = term.getvalue()
    assert "\r" in text and "3/3" in text  # a tqdm bar
    assert text.index("] bc: ") < text.index("0/3")  # BC done before the bar (and its clock) started


def test_eta_from_the_iterations_only():
    clock = iter([100.0, 110.0, 130.0])  # start, after iteration 1, after iteration 2
    out = io.StringIO()
    p = Progress(total=5, initial=0, enabled=True, every_s=0.0, stream=out, clock=lambda: next(clock))
    p.update(reward="0.5")
    p.update(reward="0.6")
    lines = out.getvalue().splitlines()
    assert lines[0] == "train: iteration 1/5 (20%), reward 0.5, 0:00:10 elapsed, eta 0:00:40"  # 10 s x 4 left
    assert lines[1] == "train: iteration 2/5 (40%), reward 0.6, 0:00:30 elapsed, eta 0:00:45"  # 15 s x 3 left


def test_disabled_prints_nothing(capsys):
    p = Progress(total=2, initial=0, enabled=False, every_s=0.0)
    p.update()
    p.close()
    assert capsys.readouterr().err == ""
