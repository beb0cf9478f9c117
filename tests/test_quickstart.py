"""The README's main command, on a tiny budget: every stage runs and leaves its result where it says."""

import json

import imageio.v2 as imageio

from dexteach.cli import main


def test_quickstart_tiny(tmp_path, capsys):
    out = tmp_path / "qs"
    assert main(["quickstart", "--out", str(out), "--demos", "2", "--iterations", "20", "--num-envs", "4",
                 "--eval-episodes", "2", "--no-progress"]) == 0
    text = capsys.readouterr().out
    run = out / "open_scissors__ibc-rl__0"
    assert (out / "demos.hdf5").is_file() and (run / "checkpoint.pt").is_file()
    assert (out / "learning_curve.png").stat().st_size > 10_000
    assert len(imageio.mimread(out / "eval.mp4")) > 10
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    events = {e["event"] for r in rows for e in r.get("events", [])}
    assert {"subtask_start", "bc"} <= events
    assert "quickstart done" in text and str(out.resolve()) in text
    # a second call reuses the demos and resumes the finished run instead of starting over
    assert main(["quickstart", "--out", str(out), "--demos", "2", "--iterations", "20", "--num-envs", "4",
                 "--eval-episodes", "2", "--no-progress"]) == 0
    assert "reusing demonstrations" in capsys.readouterr().out
