"""A directory given where an output file is expected: one line, exit 2, nothing written or changed."""

import pytest
import torch

from dexteach.cli import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("demos") / "d.hdf5"
    assert main(["demos", "synth", "--task", "open_scissors", "--count", "1", "--out", str(path)]) == 0
    return path


@pytest.mark.parametrize("cmd", [
    ["demos", "synth", "--task", "open_scissors", "--count", "1"],
    ["demos", "filter", "{demo}"],
    ["demos", "export", "{demo}", "--format", "robomimic"],
])
def test_out_dir_is_one_line(cmd, demo_file, tmp_path, capsys):
    before = demo_file.read_bytes()
    out = tmp_path / "a_dir"
    out.mkdir()
    argv = [a.replace("{demo}", str(demo_file)) for a in cmd] + ["--out", str(out)]
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--out {out} is a directory; give a file path" in err[0]
    assert list(out.iterdir()) == [] and demo_file.read_bytes() == before
