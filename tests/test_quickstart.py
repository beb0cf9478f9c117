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
    # the video is recorded by the mean-policy evaluation, whose success rate is printed and explained
    evals = [line for line in text.splitlines() if line.strip().startswith("$ dexteach eval")]
    assert len(evals) == 2 and "--video" in evals[0] and "--no-deterministic" not in evals[0]
    assert "--no-deterministic" in evals[1] and "--video" not in evals[1]
    rates = {line.split()[0]: line for line in text.splitlines()[-3:]}
    assert set(rates) == {"training", "mean", "sampled"}
    assert "eval.mp4 shows this policy" in rates["mean"] and "sampling actions as in training" in rates["sampled"]
    mean_json = json.loads([line for line in text.splitlines() if '"policy": "mean"' in line][0])
    assert f"{mean_json['success_rate']:.2f}" in rates["mean"]
    # a second call reuses the demos and resumes the finished run instead of starting over
    assert main(["quickstart", "--out", str(out), "--demos", "2", "--iterations", "20", "--num-envs", "4",
                 "--eval-episodes", "2", "--no-progress"]) == 0
    assert "reusing demonstrations" in capsys.readouterr().out


def test_readme_first_command_is_right_for_a_cpu_only_machine():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    readme = root / "README.md"
    text = readme.read_text()
    first, tests = [block.split("\n```", 1)[0] for block in text.split("```bash\n")[1:3]]
    # torch first and alone from PyTorch's CPU index, failing fast where it cannot be reached; torch is not pinned
    torch_step = ("(pip install torch --index-url https://download.pytorch.org/whl/cpu --retries 0 --timeout 10 || "
                  "echo \"no CPU-only torch reachable: the next step takes PyPI's\")")
    venv = "python -m venv .venv && . .venv/bin/activate"
    assert first == f"{venv} && {torch_step} && pip install -e . && dexteach quickstart"
    assert tests.startswith(f"{venv} && {torch_step} && pip install -e \".[")
    assert tests.endswith(" && python -m pytest -q -n auto") and "torch=" not in text and "torch<" not in text
    assert text.count("quickstart time:") == 1  # the one place the time is stated
    assert 'grep -m1 -F \'pip install -e ".[test,console,cluster]"\' README.md' in (root / ".ci/run").read_text()


def test_quickstart_help_states_no_time(capsys):
    import pytest

    with pytest.raises(SystemExit):
        main(["quickstart", "--help"])
    assert "minutes" not in capsys.readouterr().out
