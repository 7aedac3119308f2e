"""Shared fixtures: paths of the bundled assets and a writer of draw.io files into tmp_path."""

import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # tests/strategies.py

ROOT = Path(__file__).resolve().parent.parent
PRODUCTS = ROOT / "assets" / "products"
SHAKER = PRODUCTS / "shaker" / "workflow.drawio"
THESIS_DURATIONS = PRODUCTS / "shaker" / "reference.toml"
CALIBRATED = PRODUCTS / "shaker" / "calibrated.toml"

TABLE_5_9 = [  # the thesis' optimal schedule, one (YuMiR, YuMiL, Human) row per step
    ("Place_C1", "Wait", "Place_Glass"),
    ("Wait", "Press_Glass", "Place_C2"),
    ("Press_Leash", "Wait", "Wait"),
    ("Press_VortexFilter", "Press_VortexFilter", "Manual_ready"),
    ("Wait", "Place_Manual", "Screw_C1"),
    ("Wait", "Wait", "Screw_C2"),
    ("Wait", "Place_inBox", "Wait"),
]


@pytest.fixture
def write_file(tmp_path: Path):
    """Write text to a file under tmp_path and return its path."""

    def write(name: str, text: str) -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return write


@pytest.fixture
def shaker_copy(tmp_path: Path) -> Path:
    """The shaker's folder copied, for a test to edit as a user edits their product."""
    folder = tmp_path / "mine"
    shutil.copytree(PRODUCTS / "shaker", folder)
    return folder


@pytest.fixture
def no_physics(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any simulation started fails the test: what it checks is found before."""
    from cell import simulation

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a simulation was started")

    monkeypatch.setattr(simulation.CellSim, "__init__", refuse)
