"""What a tree did, for tests and the run report: statuses, retries and timeouts per stage."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

import py_trees
from py_trees.common import Status

from trees.errors import TreeError
from trees.recovery import Recovery, RetryEvent
from trees.timeout import SimTimeout


def statuses(
    root: py_trees.behaviour.Behaviour,
    nodes: Iterable[py_trees.behaviour.Behaviour] | None = None,
) -> dict[str, Status]:
    """Status of every node by name (names must be unique in the tree); ``nodes``: the
    tree's nodes when the caller has them already (``list(root.iterate())``)."""
    out: dict[str, Status] = {}
    for node in root.iterate() if nodes is None else nodes:
        if node.name in out:
            raise TreeError(f"node name '{node.name}' is used twice in the tree")
        out[node.name] = node.status
    return out


def retry_events(root: py_trees.behaviour.Behaviour) -> list[RetryEvent]:
    """Every retry of every :class:`Recovery` node, in time order."""
    events = [e for node in root.iterate() if isinstance(node, Recovery) for e in node.events]
    return sorted(events, key=lambda e: e.time)


def retries_per_stage(root: py_trees.behaviour.Behaviour) -> dict[str, int]:
    """Number of retries per recovery label (every Recovery appears, 0 if it never retried)."""
    counts: Counter[str] = Counter()
    for node in root.iterate():
        if isinstance(node, Recovery):
            counts[node.stage] += len(node.events)
    return dict(counts)


def timeouts_per_stage(root: py_trees.behaviour.Behaviour) -> dict[str, int]:
    """Number of expired :class:`SimTimeout` s per stage label."""
    counts: Counter[str] = Counter()
    for node in root.iterate():
        if isinstance(node, SimTimeout):
            counts[node.stage] += node.expirations
    return dict(counts)


def failure_reason(root: py_trees.behaviour.Behaviour) -> str:
    """``"<node>: <feedback>"`` along the failed path, outermost stage first ("" if none)."""
    if root.status != Status.FAILURE:
        return ""
    parts = []
    node: py_trees.behaviour.Behaviour | None = root
    while node is not None:
        if node.feedback_message and (
            isinstance(node, (SimTimeout, Recovery)) or not node.children
        ):
            parts.append(f"{node.name}: {node.feedback_message}")
        if not node.children:
            break
        current = getattr(node, "current_child", None)
        failed = [c for c in node.children if c.status == Status.FAILURE]
        node = (
            current
            if current is not None and current.status == Status.FAILURE
            else (failed[-1] if failed else None)
        )
    return " <- ".join(parts)
