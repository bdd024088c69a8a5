"""Shared fixtures of the Python cross-checks (tests/python, tests/mujoco): the repository root
and the release binary."""
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def root():
    return ROOT


@pytest.fixture(scope="session")
def urdf_path():
    return ROOT / "urdf" / "robossis.urdf"


@pytest.fixture(scope="session")
def robossis_bin():
    path = pathlib.Path(os.environ.get("ROBOSSIS_BIN", ROOT / "target" / "release" / "robossis"))
    if not path.exists():
        pytest.fail(f"{path} does not exist: build it with cargo build --release (scripts/test.sh does)")
    return path


def run_json(binary, *args):
    import json

    out = subprocess.run([str(binary), *args], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)
