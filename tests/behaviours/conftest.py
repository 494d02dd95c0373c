"""A clean py_trees blackboard for every test of the leaves, and a writer on it."""

from __future__ import annotations

import py_trees
import pytest
from py_trees.common import Access

from behaviours import keys
from behaviours.common import reset_blackboard


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


@pytest.fixture
def board() -> py_trees.blackboard.Client:
    """Every mission key at its initial value, and a client that may write them all."""
    reset_blackboard()
    client = py_trees.blackboard.Client(name="test-writer")
    for key in keys.ALL_KEYS:
        client.register_key(key, access=Access.WRITE)
    return client
