import os
import subprocess
import sys

import pytest

from dexteach.threads import available_cores, configure_waits, num_threads

PROBE = "import dexteach, os, sys; print(os.environ.get('OMP_WAIT_POLICY'), 'torch' in sys.modules)"


def _probe(**env):
    base = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT", "DEXTEACH_THREADS")}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**base, **env}, capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_import_makes_openmp_waits_passive_before_torch_loads():
    assert _probe() == ["PASSIVE", "False"]


@pytest.mark.parametrize("env, expected", [
    ({"OMP_WAIT_POLICY": "ACTIVE"}, "ACTIVE"),        # the user's choice wins
    ({"GOMP_SPINCOUNT": "300000"}, "None"),            # a spin count is a choice too
    ({"DEXTEACH_THREADS": "off"}, "None"),             # opt out
])
def test_user_settings_are_left_alone(env, expected):
    assert _probe(**env)[0] == expected


def test_too_late_once_torch_is_loaded(monkeypatch):
    import torch  # noqa: F401

    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    monkeypatch.delenv("GOMP_SPINCOUNT", raising=False)
    assert configure_waits() is False
    assert "OMP_WAIT_POLICY" not in os.environ


def test_num_threads_restores_the_callers_setting():
    import torch

    old = torch.get_num_threads()
    with num_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == old
    assert 1 <= available_cores() <= (os.cpu_count() or 1)
