"""End to end in headless Chromium (Playwright): a real run with the console, driven through the page.

Needs Debian's chromium (``apt-get install -y chromium``) and the playwright package; skips with one line when
either is missing. Set DEXTEACH_DOCS_SCREENSHOT=1 to also refresh docs/img/console.png from the render test.
"""

import json
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from dexteach.proc import die_with_parent

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists():
    pytest.skip("no /usr/bin/chromium: apt-get install -y chromium", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")

from dexteach.rl import save_npz, toy_demos  # noqa: E402

# with pytest-xdist, one worker runs this module (`--dist loadgroup`): one browser and one live toy run, not two
pytestmark = pytest.mark.xdist_group("console-browser")

DOCS_IMG = Path(__file__).resolve().parents[2] / "docs" / "img" / "console.png"


def _start(argv, cwd):
    """Start a dexteach process; return it and the console URL it prints."""
    proc = subprocess.Popen([sys.executable, "-m", "dexteach.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=cwd, preexec_fn=die_with_parent)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    deadline, seen = time.monotonic() + 120, []
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=1)
        except queue.Empty:
            if proc.poll() is not None:
                break
            continue
        seen.append(line)
        if line.startswith("dexteach console: http"):
            return proc, line.split(": ", 1)[1].strip()
    proc.kill()
    raise AssertionError("no console URL printed:\n" + "".join(seen))


def _stop(proc):
    proc.terminate()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()


def _events(run_dir):
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return [e for line in lines for e in json.loads(line).get("events", [])]


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    """`dexteach train --task toy --console` (ibc-rl with 3 demos; one more demo file inside the run dir)."""
    root = tmp_path_factory.mktemp("console")
    save_npz(root / "toy.npz", toy_demos(3, max_episode_steps=50))
    run = root / "run"
    (run / "extra").mkdir(parents=True)
    save_npz(run / "extra" / "more.npz", toy_demos(2, seed=7, max_episode_steps=50))
    proc, url = _start(["train", "--task", "toy", "--method", "ibc-rl", "--demos", str(root / "toy.npz"),
                        "--preset", "small", "--num-envs", "8", "--iterations", "100000", "--out", str(run),
                        "--no-progress", "--no-tensorboard", "--cfg", "torch_threads=1", "episode_window=8",
                        "--console", "--console-port", "0"], cwd=root)
    yield run, url
    _stop(proc)


def _iteration(page):
    return int(page.locator("#iteration").inner_text())


def test_watch_and_steer_a_toy_run(browser, toy_run, tmp_path):
    run, url = toy_run
    page = browser.new_page(viewport={"width": 1400, "height": 1250})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    # the curve gains points while the run trains
    page.wait_for_function("Number(document.querySelector('#c_norm').dataset.points || 0) >= 2", timeout=90_000)
    n = int(page.locator("#c_norm").get_attribute("data-points"))
    page.wait_for_function(f"Number(document.querySelector('#c_norm').dataset.points) > {n}", timeout=60_000)
    assert "ibc-rl" in page.locator("#runname").inner_text()
    sched = page.locator("#sched").inner_text()  # the current subtask named once (the toy may have switched
    named = [name for name in ("reach", "push") if name in sched]  # to push: it completes the reach by about 40)
    assert len(named) == 1 and sched.count(named[0]) == 1

    # replay: the event shows on the page and lands in metrics.jsonl
    page.get_by_role("button", name="Replay demos").click()
    page.wait_for_selector("#commands tr.k-command:has-text('teacher: replay')", timeout=60_000)
    page.wait_for_selector("#events tr.k-replay", timeout=30_000)
    assert any(e["event"] == "replay" and e["reason"] == "teacher" for e in _events(run))
    assert page.locator("#c_ret line.marker.replay").count() >= 1  # marked on the curve

    # pause: the iteration counter stops; resume: it moves again
    page.get_by_role("button", name="Pause").click()
    page.wait_for_function("document.querySelector('#status').textContent === 'paused'", timeout=60_000)
    stopped = _iteration(page)
    page.wait_for_timeout(4000)
    assert _iteration(page) == stopped
    assert page.locator("#banner").is_visible() and "Resume" in page.locator("#bannertext").inner_text()
    page.get_by_role("button", name="Resume").click()
    page.wait_for_function(f"Number(document.querySelector('#iteration').textContent) > {stopped}", timeout=60_000)

    # add a demo file from the run's folder: the count of demos goes from 3 to 5
    page.wait_for_function("document.querySelector('#demostotal').dataset.count === '3'", timeout=30_000)
    page.locator("#demofile").select_option("extra/more.npz")
    page.get_by_role("button", name="Add demos").click()
    page.wait_for_function("document.querySelector('#demostotal').dataset.count === '5'", timeout=60_000)
    assert any(e["event"] == "add_demos" for e in _events(run))
    page.screenshot(path=str(tmp_path / "console_toy.png"), full_page=True)
    assert (tmp_path / "console_toy.png").stat().st_size > 10_000
    assert errors == []


def test_a_wrong_token_is_refused(browser, toy_run):
    run, url = toy_run
    page = browser.new_page()
    page.goto(url.split("#")[0] + "#token=wrong")
    page.wait_for_function("Number(document.querySelector('#iteration').textContent) > 0", timeout=90_000)
    before = len([e for e in _events(run) if e["event"] == "command"])
    page.get_by_role("button", name="Pause").click()
    page.wait_for_selector("#feedback:has-text('refused: wrong or missing token')", timeout=10_000)
    assert page.locator("#tokenbox").is_visible()
    page.wait_for_timeout(3000)
    assert len([e for e in _events(run) if e["event"] == "command"]) == before
    assert not (run / "commands").is_dir() or not list((run / "commands").glob("[0-9]*.json"))


def test_renders_a_simulator_task_from_its_checkpoint(browser, tmp_path):
    run = tmp_path / "sim"
    argv = [sys.executable, "-m", "dexteach.cli", "train", "--task", "open_scissors", "--method", "ppo", "--preset",
            "small", "--num-envs", "4", "--iterations", "100000", "--out", str(run), "--no-progress",
            "--no-tensorboard", "--cfg", "torch_threads=1", "log.save_interval=2"]
    train = subprocess.Popen(argv, cwd=tmp_path, stdout=subprocess.DEVNULL, preexec_fn=die_with_parent)
    console = None
    try:
        deadline = time.monotonic() + 180
        while not (run / "checkpoint.pt").is_file() and time.monotonic() < deadline:
            time.sleep(1)
        console, url = _start(["console", str(run), "--port", "0", "--render-every", "2"], cwd=tmp_path)
        page = browser.new_page(viewport={"width": 1400, "height": 1250})
        page.goto(url)
        page.wait_for_function("document.querySelector('#robotimg').naturalWidth > 0", timeout=180_000)
        size = page.evaluate("[document.querySelector('#robotimg').naturalWidth, "
                             "document.querySelector('#robotimg').naturalHeight]")
        assert size == [5 * 200, 3 * 150]  # 5 moments x 3 envs
        assert "Checkpoint of iteration" in page.locator("#robotcap").inner_text()
        assert "open_scissors" in page.locator("#runname").inner_text()
        assert page.locator("button[data-cmd='replay']").is_disabled()  # ppo has no demos to replay
        assert page.locator("button[data-cmd='pause']").is_enabled()
        page.screenshot(path=str(tmp_path / "console_sim.png"), full_page=True)
        if os.environ.get("DEXTEACH_DOCS_SCREENSHOT"):
            DOCS_IMG.parent.mkdir(exist_ok=True)
            page.screenshot(path=str(DOCS_IMG), full_page=True)
    finally:
        if console is not None:
            _stop(console)
        _stop(train)


def test_waiting_for_demos_then_an_upload_lets_it_go_on(browser, tmp_path):
    from dexteach.rl.demos import ArrayDemos

    full = toy_demos(3, max_episode_steps=50)
    keep = full.subtask == 0  # demos of subtask 0 only: the learner must wait at subtask 1
    save_npz(tmp_path / "reach_only.npz", ArrayDemos(full.obs[keep], full.actions[keep], full.subtask[keep],
                                                     full.episode[keep], full.reward[keep], "toy", full.subtasks))
    save_npz(tmp_path / "both.npz", toy_demos(2, seed=5, max_episode_steps=50))
    (tmp_path / "broken.npz").write_bytes(b"PK\x03\x04 not really a zip")
    run = tmp_path / "run"
    proc, url = _start(["train", "--task", "toy", "--method", "ibc-rl", "--demos", str(tmp_path / "reach_only.npz"),
                        "--preset", "small", "--num-envs", "8", "--iterations", "100000", "--out", str(run),
                        "--no-progress", "--no-tensorboard", "--cfg", "torch_threads=1", "episode_window=8",
                        "curriculum.thresholds=[-1]", "--console", "--console-port", "0"], cwd=tmp_path)
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1250})
        page.goto(url)
        page.wait_for_function("document.querySelector('#status').textContent === 'waiting for demos'",
                               timeout=120_000)
        assert "waiting for demonstrations of subtask 1" in page.locator("#bannertext").inner_text()
        page.locator("#upload").set_input_files(str(tmp_path / "broken.npz"))
        page.get_by_role("button", name="Upload and add").click()
        page.wait_for_selector("#feedback:has-text('is not a demo file')", timeout=30_000)
        assert page.locator("#feedback").inner_text().startswith("refused:")
        page.screenshot(path=str(tmp_path / "console_waiting.png"), full_page=True)
        waited = _iteration(page)
        page.locator("#upload").set_input_files(str(tmp_path / "both.npz"))
        page.get_by_role("button", name="Upload and add").click()
        page.wait_for_selector("#feedback:has-text('uploaded and checked')", timeout=30_000)
        page.wait_for_function(f"Number(document.querySelector('#iteration').textContent) > {waited}",
                               timeout=60_000)
        page.wait_for_selector("#banner", state="hidden", timeout=30_000)
        assert [p.name.split("-", 2)[-1] for p in (run / "uploads").iterdir()] == ["both.npz"]
        kinds = [e["event"] for e in _events(run)]
        assert kinds.index("missing_demos") < kinds.index("add_demos") and "bc" in kinds[kinds.index("add_demos"):]
    finally:
        _stop(proc)


def test_experiment_folder_groups_every_run_by_task_and_method(browser, tmp_path):
    from dexteach.rl.config import PRESETS
    from dexteach.rl.toy import ToyVecEnv
    from dexteach.rl.trainer import Trainer

    exp = tmp_path / "exp"
    for method, seed in [("ppo", 0), ("ibc-rl", 0), ("ibc-rl", 1)]:
        cfg = PRESETS["small"]()
        cfg.task, cfg.method, cfg.seed, cfg.num_envs, cfg.iterations = "toy", method, seed, 8, 8
        cfg.episode_window, cfg.torch_threads, cfg.log.progress, cfg.log.tensorboard = 8, 1, False, False
        demos = None if method == "ppo" else toy_demos(3, max_episode_steps=50)
        Trainer(cfg, ToyVecEnv(8, seed=seed), demos=demos, run_dir=exp / "toy" / method / f"seed{seed}").train()
    console, url = _start(["console", str(exp), "--port", "0"], cwd=tmp_path)
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1250})
        page.goto(url)
        page.wait_for_selector("#experiment .group", timeout=60_000)
        page.wait_for_function("document.querySelectorAll('#g_toy___ibc_rl polyline').length === 2", timeout=60_000)
        assert page.locator("#experiment h2").all_inner_texts()[1:] == ["toy / ibc-rl", "toy / ppo"]
        assert page.locator("#g_toy___ppo polyline").count() == 1
        page.locator(".runlink", has_text="toy/ppo/seed0").click()
        page.wait_for_function("document.querySelector('#runname').textContent.includes('toy/ppo/seed0')",
                               timeout=30_000)
        page.wait_for_function("document.querySelector('#status').textContent === 'finished'", timeout=30_000)
        assert page.locator("button[data-cmd='pause']").is_disabled()  # a finished run has no trainer to steer
        page.screenshot(path=str(tmp_path / "console_experiment.png"), full_page=True)
    finally:
        _stop(console)


def test_a_stopped_trainer_shows_as_stopped_with_its_buttons_disabled(browser, tmp_path):
    import signal

    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "dexteach.cli", "train", "--task", "toy", "--method", "ppo",
                             "--preset", "small", "--num-envs", "4", "--iterations", "100000", "--out", str(run),
                             "--no-progress", "--no-tensorboard"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, preexec_fn=die_with_parent)
    deadline = time.monotonic() + 120
    while not (run / "checkpoint.pt").exists() and not (run / "metrics.jsonl").exists():
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) == 128 + signal.SIGTERM
    console, url = _start(["console", str(run), "--port", "0"], cwd=tmp_path)
    try:
        page = browser.new_page()
        page.goto(url)
        page.wait_for_function("document.querySelector('#status').textContent.includes('stopped')", timeout=60_000)
        buttons = page.locator("button[data-cmd], #adddemo, #uploadbtn, #synth")
        assert buttons.count() >= 5
        assert all(buttons.nth(i).is_disabled() for i in range(buttons.count()))
    finally:
        _stop(console)
