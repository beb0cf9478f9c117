"""`dexteach bc` through the CLI on a real task: it clones a tiny demo file and prints the table."""

import json
import subprocess
import sys

import pytest


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "dexteach.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def door_demos(tmp_path_factory):
    path = tmp_path_factory.mktemp("bc") / "door.hdf5"
    r = _cli("demos", "synth", "--task", "close_door", "--count", "2", "--seed", "0", "--out", str(path))
    assert r.returncode == 0, r.stderr
    return path


def test_bc_prints_the_table_with_demos_beside_the_clone(door_demos, tmp_path):
    from dexteach.demos.dataset import load_demos

    r = _cli("bc", str(door_demos), "--epochs", "0", "2", "--filter", "thesis", "none", "--episodes", "2",
             "--cfg", "bc.std=residual", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert any(line.startswith("| demos (2) |") for line in lines)
    clone_rows = [line for line in lines if line.startswith("| clone |")]
    assert len(clone_rows) == 4  # 2 filters x 2 epoch counts
    result = json.loads((tmp_path / "out" / "bc.json").read_text())
    assert (tmp_path / "out" / "bc.md").read_text().strip() == r.stdout.strip()
    rows = {(x["filter"], x["epochs"], x["policy"]): x for x in result["rows"]}
    assert len(rows) == 8 and result["demo"]["episodes"] == 2
    # 0 epochs: no BC, the std stays at the preset's 0.8; 2 epochs with std=residual: the std is set below it
    assert rows[("none", 0, "mean")]["std"] == pytest.approx(0.8)
    assert rows[("none", 2, "mean")]["std"] < 0.8
    assert rows[("none", 0, "mean")]["changed_share"] == 0.0 < rows[("thesis", 0, "mean")]["changed_share"]
    assert all(x["episodes"] == 2 for x in result["rows"])
    # success at any step (the reference's latched success) includes success at the end
    assert all(0.0 <= x["success_rate"] <= x["success_any_rate"] <= 1.0 for x in result["rows"])
    demos = load_demos(door_demos)
    assert result["demo"]["success_any_rate"] == pytest.approx(sum(ep.success.any() for ep in demos.episodes) / 2)
    assert result["demo"]["success_end_rate"] == pytest.approx(sum(ep.success[-1] for ep in demos.episodes) / 2)
    assert "success end / any" in lines[2]


def test_bc_seeds_clone_once_per_seed_as_seed_would_and_average(door_demos, tmp_path):
    common = ["--epochs", "2", "--filter", "none", "--episodes", "2", "--cfg", "bc.std=residual"]
    r = _cli("bc", str(door_demos), *common, "--seeds", "3", "5", "--out", str(tmp_path / "both"))
    assert r.returncode == 0, r.stderr
    both = json.loads((tmp_path / "both" / "bc.json").read_text())
    assert both["seeds"] == [3, 5] and [x["seed"] for x in both["rows"]] == [3, 3, 5, 5]
    # seed 5's clone, second in its process, is the clone `--seed 5` makes first in its own (bit for bit)
    r = _cli("bc", str(door_demos), *common, "--seed", "5", "--out", str(tmp_path / "one"))
    assert r.returncode == 0, r.stderr
    one = json.loads((tmp_path / "one" / "bc.json").read_text())
    assert [x for x in both["rows"] if x["seed"] == 5] == one["rows"]
    # the table: one row per setting, the means over the two seeds
    row = next(line for line in r.stdout.splitlines() if line.startswith("| clone |"))
    lines = (tmp_path / "both" / "bc.md").read_text().splitlines()
    assert "seeds 3 5" in lines[0] and "seeds whose mean policy succeeds" in lines[2]
    rows = [line for line in lines if line.startswith("| clone |")]
    assert len(rows) == 1 and row != rows[0]
    cells = [c.strip() for c in rows[0].split("|")[1:-1]]
    mean = {p: [x for x in both["rows"] if x["policy"] == p] for p in ("mean", "sampled")}
    assert cells[3] == f"{sum(x['loss_after'] for x in mean['mean']) / 2:.4f}"
    assert cells[6] == f"{sum(x['success_any_rate'] > 0 for x in mean['mean'])}/2"
    assert cells[7] == f"{sum(x['normalised_return'] for x in mean['mean']) / 2:.3f}"
    assert cells[8] == " / ".join(f"{sum(x[k] for x in mean['sampled']) / 2:.2f}"
                                  for k in ("success_rate", "success_any_rate"))
    r = _cli("bc", str(door_demos), *common, "--seeds", "1", "1")
    assert r.returncode == 2 and "--seeds lists a seed twice" in r.stderr and "Traceback" not in r.stderr


def test_bc_bad_input_is_one_line(door_demos, tmp_path):
    r = _cli("bc", str(tmp_path / "nope.hdf5"))
    assert r.returncode == 2 and "not found" in r.stderr and "Traceback" not in r.stderr
    r = _cli("bc", str(door_demos), "--subtask", "fly")
    assert r.returncode == 2 and "--subtask 'fly'" in r.stderr and "Traceback" not in r.stderr
    r = _cli("bc", str(door_demos), "--episodes", "0")
    assert r.returncode == 2 and "--episodes" in r.stderr


@pytest.mark.parametrize("task", ["grasp_and_place", "open_scissors", "close_door", "swing_cup"])
def test_bc_runs_on_every_task_of_the_registry(task, tmp_path):
    from dexteach.tasks import task_names

    assert task in task_names()
    demos = tmp_path / f"{task}.hdf5"
    r = _cli("demos", "synth", "--task", task, "--count", "1", "--seed", "1", "--out", str(demos))
    assert r.returncode == 0, r.stderr
    r = _cli("bc", str(demos), "--epochs", "1", "--filter", "none", "--episodes", "1", "--json")
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result["task"] == task and [x["policy"] for x in result["rows"]] == ["mean", "sampled"]
    from dexteach.demos.dataset import load_demos

    assert result["rows"][0]["pairs"] == load_demos(demos).episodes[0].num_steps  # every step of the one demo


def test_train_with_critic_warmup_through_the_cli(door_demos, tmp_path):
    """`--cfg bc.critic_warmup=2` on a real task: two critic-only iterations after the warm start, then PPO."""
    out = tmp_path / "run"
    r = _cli("train", "--task", "close_door", "--method", "warm-start", "--preset", "small", "--demos",
             str(door_demos), "--num-envs", "4", "--iterations", "3", "--cfg", "bc.critic_warmup=2",
             "bc.std=residual", "--out", str(out))
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    rows = [x for x in rows if "losses" in x]
    assert [x["losses"].get("critic_only") for x in rows] == [1.0, 1.0, None]
    std = [x["losses"]["std"] for x in rows]
    assert std[0] == std[1] < 0.8  # the residual std BC set, untouched by the warm-up
