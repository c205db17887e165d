"""The layering holds for the project, and the check catches each kind of violation planted in a copy."""

import shutil
from pathlib import Path

import pytest
from layering import FOLDERS, violations

ROOT = Path(__file__).resolve().parents[1]


def test_the_project_keeps_its_layering():
    assert violations(ROOT) == []


@pytest.fixture
def tree(tmp_path):
    for folder in (*FOLDERS, "neuroflyer"):
        shutil.copytree(
            ROOT / folder, tmp_path / folder, ignore=shutil.ignore_patterns("__pycache__", "*.pt", "*.net")
        )
    return tmp_path


@pytest.mark.parametrize(
    "file, code, expected",
    [
        ("envs/planted.py", "def f():\n    from neuroflyer.apps import cli\n", "nothing outside apps/"),
        ("neuroflyer/planted.py", "from neuroflyer.envs import AstrobeeEnv\n", "the core imports no project"),
        ("neuroflyer/planted.py", "from neuroflyer import netx\n", "the core imports no project"),
        ("models/planted.py", "import lava.proc.dense\n", "models/ imports no Lava"),
        (
            "train/planted.py",
            "def f():\n    from neuroflyer.processes.quantize import process\n",
            "Lava process",
        ),
        (
            "envs/planted.py",
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from neuroflyer.netx import emulator\n",
            "import cycle",
        ),
        ("netx/planted.py", "from ..apps import backends\n", "nothing outside apps/"),
        ("netx/planted.py", "from neuroflyer.processes import closed_loop\n", "netx/ imports only"),
        ("netx/host.py", "def f():\n    from neuroflyer.envs import config\n", "know no envs/"),
        ("processes/planted.py", "from neuroflyer.train import config\n", "processes/ imports only"),
        ("models/planted.py", "from neuroflyer.netx import emulator\n", "models/ imports only"),
        ("neuroflyer/__init__.py", "from neuroflyer.train import config\n", "the public face re-exports"),
        ("processes/planted.py", "from neuroflyer import SdnnPolicy\n", "not from the public face"),
    ],
)
def test_a_planted_violation_is_caught(tree, file, code, expected):
    (tree / file).write_text(code)
    found = violations(tree)
    assert any(expected in line for line in found), found
