"""`dexteach experiment run --address ADDR` against a Ray head this module starts (`ray start --head --block`).

The head gets 2 CPUs, its own temp dir and its own working directory, and is stopped (SIGTERM, then its whole
process group) when the module ends. Its working directory differs from the driver's on purpose: a Ray worker
starts in its node's directory, and the trials must still write into the driver's relative ``--out`` and read
the spec's relative demo path.
"""

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")

from dexteach.rl import save_npz, toy_demos  # noqa: E402

# two one-CPU trials (the head has 2 CPUs); the demo path is relative to the driver's working directory
SPEC = ('tasks = ["toy"]\nmethods = ["ppo", "ibc-rl"]\nseeds = 1\niterations = 2\nnum_envs = 4\ndemos = "toy.npz"\n'
        'cfg = { ppo = { num_steps = 16 } }\n[resources]\nnum_cpus = 1\nmax_retries = 0\n')
TRIALS = ["toy/ppo/seed0", "toy/ibc-rl/seed0"]
RAY_CLI = "import sys; from ray.scripts.scripts import main; sys.exit(main())"  # the `ray` command of this Python


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _stop(head: subprocess.Popen) -> bool:
    """Stop the head and everything it started; True when SIGTERM alone left no process behind."""
    head.send_signal(signal.SIGTERM)  # `ray start --block` drains the node and stops its processes
    deadline = time.monotonic() + 45
    while time.monotonic() < deadline and (head.poll() is None or _group_alive(head.pid)):
        time.sleep(0.2)
    clean = not _group_alive(head.pid)
    if not clean:
        os.killpg(head.pid, signal.SIGKILL)
    head.wait()
    return clean


@pytest.fixture(scope="module")
def ray_head():
    # a short root: Ray's unix socket paths live under it and must stay below 108 bytes
    root = Path(tempfile.mkdtemp(prefix="dxray", dir="/tmp" if os.path.isdir("/tmp") else None))
    (root / "head").mkdir()
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    cmd = [sys.executable, "-c", RAY_CLI, "start", "--head", "--block", "--port=0", "--num-cpus=2",
           f"--temp-dir={root}", "--include-dashboard=false", "--disable-usage-stats",
           "--object-store-memory=100000000", f"--ray-client-server-port={_free_port()}",
           f"--dashboard-port={_free_port()}"]
    log = root / "head.log"
    with log.open("w") as f:
        head = subprocess.Popen(cmd, cwd=root / "head", env=env, stdout=f, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        address, deadline = None, time.monotonic() + 90
        while address is None and time.monotonic() < deadline and head.poll() is None:
            found = re.search(r"--address='([^']+)'", log.read_text(errors="replace"))
            address = found and found.group(1)
            time.sleep(0.2)
        assert address, f"the Ray head did not start:\n{log.read_text(errors='replace')[-3000:]}"
        yield address, root, env
    finally:
        clean = _stop(head)
        logs = log.read_text(errors="replace")[-3000:]
        shutil.rmtree(root, ignore_errors=True)
    assert clean, f"the Ray head left processes after SIGTERM (killed now):\n{logs}"


def test_run_through_address(ray_head, tmp_path):
    address, root, env = ray_head
    save_npz(tmp_path / "toy.npz", toy_demos(3, max_episode_steps=50))
    (tmp_path / "spec.toml").write_text(SPEC)
    # relative spec, --out and demo path: they are the driver's, wherever the head's workers start
    proc = subprocess.run([sys.executable, "-m", "dexteach.cli", "experiment", "run", "spec.toml", "--out", "out",
                           "--address", address], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "2 of 2 trials done" in proc.stderr
    for key in TRIALS:
        run = tmp_path / "out" / key
        assert f"{key}: done" in proc.stderr
        assert json.loads((run / "done.json").read_text())["iterations"] == 2
        assert (run / "checkpoint.pt").is_file()
    # the relative demo path was read in the driver's directory
    assert json.loads((tmp_path / "out/toy/ibc-rl/seed0/run.json").read_text())["demos"] == str(tmp_path / "toy.npz")
    assert not any((root / "head").iterdir())  # nothing landed in the head's working directory
    # the trials ran on this head's workers (a local Ray would log under its own temp dir)
    worker_logs = [p.read_text(errors="replace") for p in (root / "session_latest" / "logs").glob("worker-*.out")]
    assert sum(":task_name:run_trial" in text for text in worker_logs) >= 1
