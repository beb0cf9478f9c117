"""Bad inputs of issue 23 through the CLI: each gives exit 2 and one line on stderr, and loses nothing.

Each case failed on 12f4b46 (a traceback, a MemoryError, a silent acceptance or an empty output file).
"""

from __future__ import annotations

import errno
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from dexteach.cli import main
from dexteach.demos.dataset import DemoDataset, load_demos, save_demos
from dexteach.demos.episode import Episode
from dexteach.rl import save_npz, toy_demos

torch.set_num_threads(1)
TINY = ["--task", "toy", "--preset", "small", "--num-envs", "8", "--policy.actor-hidden", "16",
        "--policy.critic-hidden", "16", "--no-progress", "--no-tensorboard"]


def one_line(capsys, argv: list[str], *needles: str) -> str:
    """Run the CLI in-process; assert exit 2 and a single stderr line containing every needle."""
    capsys.readouterr()
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert "\n" not in err and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


def make_episode(t: int, seed: int) -> Episode:
    rng = np.random.default_rng(seed)
    return Episode(obs=rng.normal(size=(t + 1, 7)), actions=rng.uniform(-1, 1, (t, 52)),
                   actions_raw=rng.uniform(-1, 1, (t, 52)), states=rng.normal(size=(t + 1, 5)),
                   rewards=rng.normal(size=t), terminations=np.arange(t) == t - 1, truncations=np.zeros(t, bool),
                   success=np.zeros(t, bool), subtask=(np.arange(t) >= t // 2).astype(np.int8),
                   hand_joints=np.zeros((t, 2, 26, 3)), hand_valid=np.ones((t, 2, 26), bool),
                   palm=np.zeros((t, 2, 7)), timestamps=np.arange(t) / 60.0, teacher="t", seed=seed)


def make_demo_file(path: Path, episodes: int = 2, t: int = 12) -> Path:
    eps = [make_episode(t, i) for i in range(episodes)]
    return save_demos(DemoDataset(eps, "open_scissors", ("reach", "manipulation")), path)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "r"
    assert main(["train", *TINY, "--method", "ppo", "--iterations", "2", "--out", str(out)]) == 0
    return out


# ---- unbounded values: one line from the config checkers (rl/config.py BOUNDS, tasks/config.py BOUNDS) -----
@pytest.mark.parametrize("flags, needle", [
    (["--seed", "18446744073709551616"], "seed="),
    (["--num-envs", "99999999999999999999999"], "num_envs="),
    (["--num-envs", "1000000000000"], "num_envs="),
    (["--cfg", "torch_threads=100000"], "torch_threads="),
    (["--cfg", "filter.k=0"], "filter.k="),
    (["--device", "banana"], "device"),
    (["--cfg", "bc.aux_decay=2"], "bc.aux_decay=2: expected a finite float in [0, 1]"),
    (["--cfg", "bc.aux_weight=nan"], "bc.aux_weight="),
    (["--cfg", "bc.critic_warmup=-1"], "bc.critic_warmup=-1"),
])
def test_train_value_out_of_bounds(flags, needle, capsys, tmp_path):
    one_line(capsys, ["train", *TINY, "--method", "ppo", "--iterations", "1", "--out", str(tmp_path / "r"),
                      *flags], needle)
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("pair, needle", [
    ("timestep=nan", "timestep"), ("max_episode_steps=-1", "max_episode_steps"), ("nthread=-3", "nthread"),
    ("clip_obs=-1", "clip_obs"), ("obs_noise=[1e9,1e9]", "obs_noise"), ("env_spacing=0", "env_spacing=0"),
    ("obs_frame=banana", "unknown obs_frame 'banana'"), ("hand_start=isaac", "unknown hand_start 'isaac'"),
])
def test_env_value_out_of_bounds(pair, needle, capsys, tmp_path):
    one_line(capsys, ["train", "--task", "open_scissors", "--method", "ppo", "--num-envs", "1", "--no-progress",
                      "--out", str(tmp_path / "r"), "--env", pair], needle)


@pytest.mark.parametrize("task, pair, needle", [
    ("close_door", "door_density=0", "door_density=0: expected a finite float in (0, 100000]"),
    ("close_door", "door_handle_height=5", "door_handle_height=5: expected a finite float in (0, 2]"),
    ("swing_cup", "cup_mass=-1", "cup_mass=-1: expected a finite float in (0, 100]"),
    ("open_scissors", "base_linear_damping=1e300", "base_linear_damping=1e+300: expected a finite float in [0,"),
    ("open_scissors", "scissors_geometry=partnet", "unknown scissors_geometry 'partnet'"),
])
def test_physics_field_out_of_bounds(task, pair, needle, capsys, tmp_path):
    """The physics-set fields (i22) have bounds too: a zero density or mass, a door 5 m up, a damping of 1e300."""
    one_line(capsys, ["demos", "synth", "--task", task, "--count", "1", "--out", str(tmp_path / "d.hdf5"),
                      "--env", pair], needle)
    assert not (tmp_path / "d.hdf5").exists()


# ---- demo files -------------------------------------------------------------------------------------------
def _inflate(path: Path, steps: int) -> None:
    """Redeclare episode 0 of `path` as `steps` steps long with chunked, unwritten datasets (a few kB on disk)."""
    with h5py.File(path, "a") as f:
        g = f["episode_0"]
        g.attrs["total_steps"] = steps
        for grp in (g, g["infos"]):
            for name in [k for k in grp if isinstance(grp[k], h5py.Dataset)]:
                d = grp[name]
                rows = steps + 1 if name in ("observations", "states") else steps
                shape, dtype = (rows, *d.shape[1:]), d.dtype
                del grp[name]
                grp.create_dataset(name, shape=shape, dtype=dtype, chunks=(min(rows, 1024), *shape[1:]))


@pytest.mark.parametrize("steps", [500_000, 10**11])
def test_huge_declared_shapes_refused_before_reading(steps, capsys, tmp_path):
    path = make_demo_file(tmp_path / "d.hdf5")
    _inflate(path, steps)
    assert path.stat().st_size < 5_000_000
    for argv in (["demos", "info", str(path)], ["demos", "filter", str(path), "--out", str(tmp_path / "f.hdf5")],
                 ["train", *TINY, "--task", "open_scissors", "--demos", str(path), "--out", str(tmp_path / "r")]):
        one_line(capsys, argv, f"declares {steps} steps")


def test_declared_rows_must_match_total_steps(capsys, tmp_path):
    path = make_demo_file(tmp_path / "d.hdf5")
    with h5py.File(path, "a") as f:
        del f["episode_1/actions"]
        f["episode_1"].create_dataset("actions", shape=(400, 52), dtype="f4", chunks=(100, 52))
    one_line(capsys, ["demos", "info", str(path)], "episode 1 declares actions of shape (400, 52)", "(12, 52)")


@pytest.mark.parametrize("where", ["file", "episode"])
def test_dexteach_attribute_not_an_object(where, capsys, tmp_path):
    path = make_demo_file(tmp_path / "d.hdf5")
    with h5py.File(path, "a") as f:
        (f if where == "file" else f["episode_0"]).attrs["dexteach"] = json.dumps([1, 2])
    for cmd in ("info", "filter", "plot", "replay", "export"):
        extra = {"plot": ["--out", str(tmp_path / "p.png")], "export": ["--format", "robomimic", "--out",
                                                                         str(tmp_path / "x.hdf5")]}.get(cmd, [])
        one_line(capsys, ["demos", cmd, str(path), *extra], "'dexteach' attribute must be a JSON object")


@pytest.mark.parametrize("name", ["rewards", "observations", "actions"])
def test_nan_in_demos_refused_at_load(name, capsys, tmp_path):
    path = make_demo_file(tmp_path / "d.hdf5")
    with h5py.File(path, "a") as f:
        d = f[f"episode_1/{name}"]
        a = d[()]
        a[(4,) + (0,) * (a.ndim - 1)] = np.nan
        d[...] = a
    one_line(capsys, ["demos", "info", str(path)], "episode 1", name.replace("observations", "obs"), "NaN",
             "step 4")


def test_nan_reward_in_npz_refused(capsys, tmp_path):
    demos = toy_demos(2)
    demos.reward[3] = np.nan
    save_npz(tmp_path / "d.npz", demos)
    one_line(capsys, ["train", *TINY, "--demos", str(tmp_path / "d.npz"), "--out", str(tmp_path / "r")],
             "'reward' contains NaN", "step 3")
    assert not (tmp_path / "r").exists()


def test_text_npz_refused(capsys, tmp_path):
    (tmp_path / "d.npz").write_text("hello\n")
    one_line(capsys, ["train", *TINY, "--demos", str(tmp_path / "d.npz"), "--out", str(tmp_path / "r")],
             "is not a demo file")


@pytest.mark.parametrize("cmd", ["filter", "export"])
def test_empty_file_not_filtered_or_exported(cmd, capsys, tmp_path):
    path = save_demos(DemoDataset([], "open_scissors", ("reach", "manipulation"), obs_dim=7, action_dim=52),
                      tmp_path / "empty.hdf5")
    out = tmp_path / "out.hdf5"
    extra = ["--out", str(out)] + (["--format", "robomimic"] if cmd == "export" else [])
    one_line(capsys, ["demos", cmd, str(path), *extra], "0 episodes")
    assert not out.exists()


# ---- eval, checkpoints, divergence, a full disk -----------------------------------------------------------
def test_eval_bad_device_and_video(run_dir, capsys):
    one_line(capsys, ["eval", str(run_dir), "--device", "banana"], "banana")
    one_line(capsys, ["eval", str(run_dir), "--video", "/proc/nope.mp4"], "/proc/nope.mp4", "cannot write")
    # kept policies: none kept, a missing iteration, --kept with --iteration
    one_line(capsys, ["eval", str(run_dir), "--kept"], "keeps no policies (train with --cfg log.keep_every=N)")
    one_line(capsys, ["eval", str(run_dir), "--iteration", "1"], "kept no policy at iteration 1; it keeps none")
    one_line(capsys, ["eval", str(run_dir), "--kept", "--iteration", "1"], "goes without --iteration and --video")


def test_nan_weights_checkpoint_refused_by_eval_and_resume(run_dir, capsys, tmp_path):
    import shutil

    run = tmp_path / "r"
    shutil.copytree(run_dir, run)
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    name = next(iter(state["ppo"]["policy"]))
    state["ppo"]["policy"][name].fill_(float("nan"))
    torch.save(state, run / "checkpoint.pt")
    one_line(capsys, ["eval", str(run)], "NaN or inf", name)
    one_line(capsys, ["train", "--resume", str(run), "--iterations", "4"], "NaN or inf", name)


def test_diverging_learning_rate_stops_in_one_line(capsys, tmp_path):
    out = tmp_path / "r"
    err = one_line(capsys, ["train", *TINY, "--method", "ppo", "--iterations", "20", "--out", str(out),
                            "--ppo.learning-rate", "1e10"], "diverged in iteration 1", "no checkpoint")
    assert "learning_rate" in err
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert all(r.get("iteration", 0) < 1 for r in rows)  # nothing of the diverged iteration is logged


def test_divergence_keeps_the_last_good_checkpoint(tmp_path, cfg_factory=None):
    from dexteach.errors import DexteachError
    from dexteach.rl import ToyVecEnv, Trainer, small
    from dexteach.rl.runio import load_checkpoint

    cfg = small()
    cfg.method, cfg.num_envs, cfg.policy.actor_hidden, cfg.policy.critic_hidden = "ppo", 8, (16,), (16,)
    cfg.log.progress = cfg.log.tensorboard = False
    cfg.log.save_interval, cfg.iterations = 2, 10
    tr = Trainer(cfg, ToyVecEnv(8), run_dir=tmp_path)

    class Poison:  # after iteration 3 the update "diverges"
        name = "poison"

        def on_start(self, trainer): ...

        def after_iteration(self, trainer, metrics):
            if trainer.iteration == 3:
                next(trainer.policy.parameters()).data.fill_(float("nan"))

        def logged(self):
            return {}

        def state_dict(self):
            return {}

        def load_state_dict(self, state): ...

    tr.plugins.append(Poison())
    with pytest.raises(DexteachError, match=r"diverged in iteration 3.*checkpoint \(iteration 2\) is kept"):
        tr.train()
    state = load_checkpoint(tmp_path / "checkpoint.pt")
    assert state["iteration"] == 2
    assert all(torch.isfinite(v).all() for v in state["ppo"]["policy"].values())


def test_full_disk_at_a_checkpoint_is_one_line(capsys, tmp_path, monkeypatch):
    import dexteach.rl.runio as runio

    saved = []
    real = torch.save

    def save(obj, f, *a, **k):
        if saved:  # the second checkpoint meets a full disk
            Path(f).write_bytes(b"partial")
            raise OSError(errno.ENOSPC, "No space left on device")
        saved.append(f)
        return real(obj, f, *a, **k)

    monkeypatch.setattr(runio.torch, "save", save)
    out = tmp_path / "r"
    one_line(capsys, ["train", *TINY, "--method", "ppo", "--iterations", "6", "--log.save-interval", "2",
                      "--out", str(out)], "stopped at iteration 4", "No space left", "previous one is kept")
    assert runio.load_checkpoint(out / "checkpoint.pt")["iteration"] == 2
    assert not [p for p in out.iterdir() if p.name.startswith(".checkpoint")]  # no temp file left


def test_one_line_in_a_subprocess(tmp_path):
    """The same path as a user: a fresh process, no traceback (the huge HDF5 case, fast to build)."""
    path = make_demo_file(tmp_path / "d.hdf5")
    _inflate(path, 10**11)
    r = subprocess.run([sys.executable, "-m", "dexteach.cli", "demos", "info", str(path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "declares" in r.stderr, r.stderr
    assert load_demos  # the loader the CLI, trainer and console share


@pytest.mark.parametrize("argv, needle", [
    (["train", "--foo"], "Unrecognized options: --foo"), (["train", "--seed", "abc"], "--seed"),
    (["train", "--method", "bad"], "'bad'"), (["demos", "info"], "PATH"), (["eval"], "PATH"),
    (["train", "--ppo.gamma"], "--ppo.gamma"), (["demos", "info", "a", "b"], "b"),
    (["demos", "synth", "--task", "x"], "--out"),
])
def test_parse_errors_are_one_line(argv, needle, capsys):
    """tyro's boxed errors, flattened by the CLI: one line, exit 2, with the --help pointer."""
    err = one_line(capsys, argv, needle, f"dexteach {' '.join(a for a in argv[:2] if not a.startswith('-'))}")
    assert err.endswith("--help)") and "\u2502" not in err and "\u2500" not in err
