"""A clean py_trees blackboard per test; the fakes of tests/behaviours are importable."""

from __future__ import annotations

import sys
from pathlib import Path

import py_trees
import pytest

_FAKES = str(Path(__file__).resolve().parents[1] / "behaviours")
if _FAKES not in sys.path:
    sys.path.insert(0, _FAKES)


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()
