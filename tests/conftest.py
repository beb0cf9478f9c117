import os

import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _in_tmp_cwd(tmp_path, monkeypatch):
    # MuJoCo writes MUJOCO_LOG.TXT into the working directory; keep the repo clean
    monkeypatch.chdir(tmp_path)
    os.environ.setdefault("MUJOCO_GL", "egl")
