"""A bounded recovery node (Nav2's ``RecoveryNode``): try, recover, try again, give up."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import py_trees
from py_trees.common import Status

from core.errors import ConfigError
from trees.clock import Clock


@dataclass(frozen=True)
class RetryEvent:
    """One recovery that succeeded and led to a retry of the child."""

    stage: str  # the Recovery's stage label
    time: float  # [s] sim time at which the retry was decided
    cause: str  # "<leaf name>: <feedback message>" of the failure that triggered it


class Recovery(py_trees.composites.Selector):
    """Tick ``child``; when it fails, tick ``recovery`` and then ``child`` again, bounded.

    * child SUCCESS -> SUCCESS; child RUNNING -> RUNNING.
    * child FAILURE with fewer than ``num_retries`` retries used -> the recovery branch is
      ticked in the same tick; while it is RUNNING so is this node; when it succeeds the
      retry is recorded (:attr:`events`) and the child is ticked afresh in the same tick
      (no idle tick); when it fails this node fails.
    * child FAILURE with every retry used -> FAILURE.

    It is a fallback (a Selector, drawn as one) with its own tick: the recovery branch
    never runs while the child is RUNNING. The retry budget is reset each time the node is
    entered afresh. :attr:`events` keeps every retry over the node's lifetime, so the report
    can list retries per stage.
    """

    def __init__(
        self,
        name: str,
        child: py_trees.behaviour.Behaviour,
        recovery: py_trees.behaviour.Behaviour,
        num_retries: int,
        clock: Clock,
        stage: str | None = None,
    ) -> None:
        super().__init__(name, memory=True, children=[child, recovery])
        if num_retries < 0:
            raise ConfigError(f"{name}: num_retries must be >= 0, got {num_retries}")
        self.child = child
        self.recovery = recovery
        self.num_retries = num_retries
        self.clock = clock
        self.stage = stage if stage is not None else name
        self.retries = 0  # retries used in the current activation
        self.events: list[RetryEvent] = []  # every retry, over the node's lifetime
        self._recovering = False
        self._cause = ""

    @staticmethod
    def describe_failure(node: py_trees.behaviour.Behaviour) -> str:
        """``"<leaf>: <feedback>"`` of the node where the failed subtree stopped."""
        tip = node.tip() or node
        return f"{tip.name}: {tip.feedback_message}"

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """Child, recovery, child again... (see the class docstring)."""
        if self.status != Status.RUNNING:
            self.retries = 0
            self._recovering = False
            for node in self.children:
                if node.status != Status.INVALID:
                    node.stop(Status.INVALID)
            self.initialise()
        while True:
            if not self._recovering:
                self.current_child = self.child
                yield from self.child.tick()
                if self.child.status == Status.SUCCESS:
                    self.feedback_message = f"succeeded after {self.retries} retries"
                    self.stop(Status.SUCCESS)
                    break
                if self.child.status == Status.RUNNING:
                    self.feedback_message = (
                        f"running (retries used {self.retries}/{self.num_retries})"
                    )
                    self.status = Status.RUNNING
                    break
                self._cause = self.describe_failure(self.child)
                if self.retries >= self.num_retries:
                    self.feedback_message = f"gave up after {self.retries} retries: {self._cause}"
                    self.stop(Status.FAILURE)
                    break
                self._recovering = True
                if self.recovery.status != Status.INVALID:
                    self.recovery.stop(Status.INVALID)
            self.current_child = self.recovery
            yield from self.recovery.tick()
            if self.recovery.status == Status.RUNNING:
                self.feedback_message = f"recovering from {self._cause}"
                self.status = Status.RUNNING
                break
            if self.recovery.status != Status.SUCCESS:
                why = self.describe_failure(self.recovery)
                self.feedback_message = f"recovery failed ({why}) after {self._cause}"
                self.stop(Status.FAILURE)
                break
            # recovered: record the retry and tick the child again in this same tick
            self.retries += 1
            self.events.append(RetryEvent(self.stage, self.clock(), self._cause))
            self._recovering = False
        yield self
