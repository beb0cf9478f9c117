"""`demos synth --strategy K`: every demo by a teacher of one strategy (a person who keeps one way of doing it).

Demo i is teacher k = K + n i (n: the task's strategies), so the file is demos K, K + n, ... of a plain run,
bit for bit, on every registered task; the file records the strategy, `--append` goes on with it and refuses
another, and bad values get one line.
"""

import json

import numpy as np
import pytest
import torch

from dexteach.cli import main
from dexteach.demos import load_demos
from dexteach.demos.teachers import TEACHERS
from dexteach.tasks import task_names

torch.set_num_threads(1)
SHORT = ["--max-steps", "12", "--hold-steps", "0"]


def _synth(task, out, *extra):
    assert main(["demos", "synth", "--task", task, "--out", str(out), *SHORT, *extra]) == 0
    return load_demos(out)


@pytest.mark.parametrize("task", task_names())
def test_one_strategy_is_the_plain_runs_demos_of_that_strategy(task, tmp_path):
    n = TEACHERS[task].num_strategies
    one = _synth(task, tmp_path / "one.hdf5", "--count", "2", "--strategy", "1")
    plain = _synth(task, tmp_path / "plain.hdf5", "--count", str(n + 2))
    assert one.config["strategy"] == 1 and "strategy" not in plain.config
    for got, want in zip(one.episodes, [plain.episodes[1], plain.episodes[1 + n]], strict=True):
        assert got.teacher == want.teacher and got.teacher.endswith("-s1") and got.seed == want.seed
        assert np.array_equal(got.obs, want.obs) and np.array_equal(got.actions_raw, want.actions_raw)


def test_append_goes_on_with_the_strategy_and_refuses_another(tmp_path, capsys):
    path = tmp_path / "d.hdf5"
    _synth("close_door", path, "--count", "1", "--strategy", "2")
    assert main(["demos", "synth", "--task", "close_door", "--out", str(path), *SHORT, "--count", "1",
                 "--strategy", "2", "--append"]) == 0
    ds = load_demos(path)
    assert [ep.teacher for ep in ds.episodes] == ["close_door-k2-s2", "close_door-k5-s2"]
    assert [ep.seed for ep in ds.episodes] == [2, 5]
    before = path.read_bytes()
    capsys.readouterr()
    assert main(["demos", "synth", "--task", "close_door", "--out", str(path), *SHORT, "--count", "1",
                 "--append"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "recorded with strategy 2, this recording uses None" in err
    assert path.read_bytes() == before
    capsys.readouterr()
    assert main(["demos", "info", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["strategy"] == 2


@pytest.mark.parametrize("extra,needle", [
    (["--strategy", "3"], "--strategy must be 0..2: swing_cup's teachers have 3 strategies"),
    (["--strategy", "-1"], "--strategy must be 0..2"),
    (["--strategy", "0", "--expert", "no-such-run"], "not an --expert's"),
])
def test_bad_strategy_is_one_line_and_writes_nothing(extra, needle, tmp_path, capsys):
    out = tmp_path / "d.hdf5"
    capsys.readouterr()
    assert main(["demos", "synth", "--task", "swing_cup", "--out", str(out), "--count", "1", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and needle in err, err
    assert not out.exists()
