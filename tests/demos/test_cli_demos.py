"""`dexteach demos ...` on tiny inputs, and one-line errors (exit 2) for bad files."""

import json

import pytest
import torch

from dexteach.cli import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("demos") / "d.hdf5"
    assert main(["demos", "synth", "--task", "open_scissors", "--count", "2", "--out", str(path)]) == 0
    return path


def test_synth_info(demo_file, capsys):
    capsys.readouterr()
    assert main(["demos", "info", str(demo_file), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["task"] == "open_scissors" and info["episodes"] == 2
    assert all(set(r["subtasks"]) == {"reach", "manipulation"} for r in info["per_episode"])


def test_filter_plot_replay(demo_file, tmp_path, capsys):
    out = tmp_path / "f.hdf5"
    assert main(["demos", "filter", str(demo_file), "--out", str(out), "--k", "4"]) == 0
    assert main(["demos", "filter", str(out), "--epsilon", "0.2"]) == 0  # re-runnable on its own output
    assert main(["demos", "plot", str(out), "--out", str(tmp_path / "fig.png")]) == 0
    assert (tmp_path / "fig.png").stat().st_size > 0
    capsys.readouterr()
    assert main(["demos", "replay", str(out), "--mode", "states", "--episode", "1"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["max_obs_err"] == 0.0


@pytest.mark.parametrize("argv", [
    ["demos", "info", "does-not-exist.hdf5"],
    ["demos", "replay", "does-not-exist.hdf5"],
    ["demos", "synth", "--task", "no_such_task", "--out", "x.hdf5"],
])
def test_bad_input_exit_2_one_line(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dexteach demos") and "\n" not in err


def test_wrong_task_and_corrupt_file(demo_file, tmp_path, capsys):
    from dexteach.commands.demos import _load
    from dexteach.errors import DexteachError

    with pytest.raises(DexteachError, match="task"):
        _load(demo_file, "close_door")
    bad = tmp_path / "bad.hdf5"
    bad.write_bytes(b"not an hdf5 file")
    capsys.readouterr()
    assert main(["demos", "info", str(demo_file), "--task", "close_door"]) == 2
    assert "close_door" in capsys.readouterr().err
    assert main(["demos", "info", str(bad)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
