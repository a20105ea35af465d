"""The daemon's states, the answer a state's handler gives (Go: the next state and why, or None to stay), and
the machine that makes the transitions (each logged with its reason). docs/loop.md has the whole loop.

    STARTUP ──self-check ok, body straight──▶ ACQUIRE ──marker fix──▶ FOLLOW ──target reached──▶ GOAL
       ▲                                         │                    │
       │                                         │                    └─no fix for fix_stop_after_s─▶ ACQUIRE
       │                                         └─no marker within startup.acquire_timeout_s (exit 3)─▶ SAFE
       └──joint bus back── RECOVER ◀──joint bus lost (timeout, unplug) from STARTUP/ACQUIRE/FOLLOW
                              └──not back within recovery.joint_bus_fault_after_s──▶ FAULT
    any state ──device fault past its limit, pan overheating/voltage, bad controller output, every tick late
                for recovery.overrun_fault_after_s, any other exception (a bug: `internal`)──▶ FAULT ──▶ SAFE
    any state ──SIGTERM/SIGINT, the run's time limit (exit 0)──▶ SAFE
    SAFE: gait stopped, joints straight, pan centred (the safe pose, sent on the tick SAFE is entered); terminal.

FOLLOW, GOAL, FAULT and SAFE act on the tick they are entered (ACT_ON_ENTRY): FOLLOW's first policy step, GOAL's
straight joints, FAULT's hand-over to SAFE and SAFE's safe pose go out on that tick, not one later.
Transient device errors (a pan timeout, a rejected joint frame) change no state: they are retried with
backoff by the link supervisors (firmware_py/devices/supervision/) and reported as /fault fault_seen /
device_fault / device_recovered.
"""
from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


# not StrEnum: it would change str(State.GOAL) and f"{State.GOAL}" from 'State.GOAL' to 'goal_reached'
class State(str, enum.Enum):  # noqa: UP042
    STARTUP = "startup"
    ACQUIRE = "acquire"
    FOLLOW = "follow"
    RECOVER = "recover"  # joint bus lost: servos hold their last pulse, reconnecting with backoff
    GOAL = "goal_reached"
    FAULT = "fault"
    SAFE = "safe"


TERMINAL = frozenset({State.GOAL, State.SAFE})
ACT_ON_ENTRY = frozenset({State.FOLLOW, State.GOAL, State.FAULT, State.SAFE})


@dataclass(frozen=True)
class Go:
    """A handler's answer: go to `state`, for `reason`. `exit_code`: the process's, for a stop; `fault`: the
    kind of fault (device, controller, overrun, internal), for FAULT."""

    state: State
    reason: str
    exit_code: int | None = None
    fault: str | None = None

    @staticmethod
    def to_fault(kind: str, reason: str) -> Go:
        return Go(State.FAULT, f"{kind}: {reason}", fault=kind)

    @staticmethod
    def to_safe(reason: str, exit_code: int) -> Go:
        return Go(State.SAFE, reason, exit_code=exit_code)


@dataclass
class Transition:
    t_s: float
    old: State
    new: State
    reason: str


class StateMachine:
    def __init__(self, log: Any, on_change: Callable[[Transition], None] | None = None):
        self.state = State.STARTUP
        self.since_s = 0.0
        self.history: list[Transition] = []
        self._log = log
        self._on_change = on_change

    def go(self, new: State, t_s: float, reason: str) -> None:
        if new == self.state:
            return
        tr = Transition(t_s, self.state, new, reason)
        self.history.append(tr)
        self._log.info("state", old=tr.old.value, new=new.value, reason=reason, t_s=round(t_s, 4))
        self.state, self.since_s = new, t_s
        if self._on_change:
            self._on_change(tr)

    def halt(self, t_s: float, reason: str) -> None:
        """SAFE without the on-change callback: only for the last resort, when the fault path itself failed
        (the callback records the transition, and the recorder may be what is broken)."""
        self.history.append(Transition(t_s, self.state, State.SAFE, reason))
        self.state, self.since_s = State.SAFE, t_s
        try:
            self._log.error("state", old=self.history[-1].old.value, new=State.SAFE.value, reason=reason,
                            t_s=round(t_s, 4))
        except Exception:  # noqa: BLE001, S110 - nothing more to do about a log that fails here
            pass

    def time_in_state(self, t_s: float) -> float:
        return t_s - self.since_s
