"""Mitigation policies, one per fault class: what the platoon is told once a class is decided.

A policy is a small object that turns a :class:`Decision` (a class and the member it was located at) into its
orders on one run's row of a :class:`~qbot_lab.sim.mitigation.Mitigation`. It sees the decision only, never
the run's true label; a new fault class registers its own policy with :func:`register_policy`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from qbot_lab.errors import QbotLabError
from qbot_lab.sim.mitigation import Mitigation

__all__ = ["Decision", "Policy", "register_policy", "policy_for", "policy_names", "act"]


@dataclass(frozen=True)
class Decision:
    """A held decision: the class ``label`` and the member it was located at (1-based robot; None: unknown)."""

    label: str
    robot: int | None = None


class Policy:
    """Subclass, set ``fault`` (the class it answers) and implement :meth:`order`."""

    fault: ClassVar[str]

    def order(self, decision: Decision, plan: Mitigation, run: int) -> None:
        """Write this class' orders into row ``run`` of ``plan`` (which starts with no orders)."""
        raise NotImplementedError


_POLICIES: dict[str, Policy] = {}


def register_policy(policy: Policy) -> Policy:
    """Make ``policy`` the answer to its fault class (replacing any earlier one)."""
    _POLICIES[policy.fault] = policy
    return policy


def policy_names() -> tuple[str, ...]:
    """The classes that have a policy."""
    return tuple(_POLICIES)


def policy_for(label: str) -> Policy:
    """The policy of class ``label``."""
    try:
        return _POLICIES[label]
    except KeyError:
        raise QbotLabError(f"no mitigation policy for class {label!r}; known: {', '.join(_POLICIES)} "
                           "(register one with qbot_lab.loop.policies.register_policy)") from None


def act(decisions: list[Decision], robots: int) -> Mitigation:
    """The platoon's orders for one decision per run."""
    plan = Mitigation.none(len(decisions), robots)
    for run, decision in enumerate(decisions):
        policy_for(decision.label).order(decision, plan, run)
    return plan


def _receiver(decision: Decision, plan: Mitigation) -> int | None:
    """The 0-based follower a link fault was located at, if it is a follower."""
    robot = decision.robot
    return robot - 1 if robot is not None and 2 <= robot <= plan.follow_range.shape[1] else None


class Healthy(Policy):
    """No fault: no orders."""

    fault = "none"

    def order(self, decision, plan, run):
        pass


@dataclass
class DistrustLink(Policy):
    """False data on a link: its receiver stops trusting the payload and follows its predecessor from range
    (every follower, if the receiver is unknown). The fault zoo's message attacks get the same answer."""

    fault: str = "fdi"

    def order(self, decision, plan, run):
        follower = _receiver(decision, plan)
        if follower is None:
            plan.follow_range[run, 1:] = True
        else:
            plan.follow_range[run, follower] = True


@dataclass
class DiscardStale(Policy):
    """Messages held back: the receiver reads each message's send time, discards any older than ``max_age`` s
    and then follows from range (every follower, if the receiver is unknown)."""

    fault: ClassVar[str] = "delay"
    max_age: float = 0.5

    def order(self, decision, plan, run):
        follower = _receiver(decision, plan)
        if follower is None:
            plan.max_age[run, 1:] = self.max_age
        else:
            plan.max_age[run, follower] = self.max_age


@dataclass
class SlowAndWiden(Policy):
    """A noisy motor: the faulty robot is told, every follower holds its gap from range, widened by
    ``gap_scale``, and the leader slows to ``speed_scale`` of its reference. A robot's other physical faults (a
    weakened motor, an encoder that loses counts) get the same answer."""

    fault: str = "motor"
    gap_scale: float = 1.3
    speed_scale: float = 0.6

    def order(self, decision, plan, run):
        if decision.robot is not None:
            plan.flagged[run, decision.robot - 1] = True
        plan.follow_range[run, 1:] = True
        plan.gap_scale[run] = self.gap_scale
        plan.speed_scale[run] = self.speed_scale


class DosStale(DiscardStale):
    """Bursty loss (denial of service): as for delay, messages too old are discarded for range."""

    fault = "dos"


@dataclass
class RangeOnly(Policy):
    """A fault the classifier knows not (``unknown``): every follower follows its predecessor from range, whatever
    the links say (the conservative law: no message is trusted, no robot singled out)."""

    fault: ClassVar[str] = "unknown"

    def order(self, decision, plan, run):
        plan.follow_range[run, 1:] = True


#: The fault zoo's message attacks, each answered as false data is, and its physical faults, answered as a motor's.
_ATTACKS = ("bias", "scaling", "stale", "random_speed", "stop", "replay")
_PHYSICAL = ("torque", "encoder")

for _policy in (Healthy(), DistrustLink(), DiscardStale(), SlowAndWiden(), DosStale(), RangeOnly(),
                *(SlowAndWiden(fault) for fault in _PHYSICAL), *(DistrustLink(attack) for attack in _ATTACKS)):
    register_policy(_policy)
