"""Shared test setup: headless rendering, and MuJoCo's log file kept out of the repo."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # must precede the first `import mujoco`

import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _run_in_tmp_dir(tmp_path, monkeypatch):
    # MuJoCo writes MUJOCO_LOG.TXT into the working directory on warnings.
    monkeypatch.chdir(tmp_path)
