"""
One control step as the controller node and the offline simulator both take it.

`ControlStep` holds the active law and answers a state stamped t_k with the command stamped
t_k: it matches states with commands that may arrive in any order, applies a requested law or
gain change at the next step (a fresh law, re-anchored there so that its s starts at exactly
zero; only when the active law or its own gains change value), and when a state's command
was lost (a reference falling behind in real time) takes the next command rather than wait for
ever, counting it. What is waiting is bounded: when more than
`max_waiting` states (or commands) wait, the one farthest in time from the one just added is
dropped and counted (the oldest, or a far-future stamp a foreign publisher sent). An answer whose
torque, x1 or s is not finite (a state or command with huge numbers) is not given, and counted.
The attitude error stays continuous through 180 degrees (`error_dynamics.lift_mrp`): each
step's x1 is lifted next to the previous one, and the law is re-anchored where the lift falls
back.

Stamps are integer nanoseconds (t_k = k dt_ns), as ROS stamps are.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Dict, List, Optional

from pendulum3d_ros.core.controllers import ControllerConfig, ControlOutput
from pendulum3d_ros.core.error_dynamics import Command, DEFAULT_LIFT_LIMIT, error_state
from pendulum3d_ros.core.plant import PlantParams
from pendulum3d_ros.core.vec3 import Vec

#: States or commands kept waiting for their partner, at most.
MAX_WAITING = 1000


@dataclass(frozen=True)
class Answer:
    """The torque answering the state stamped `ns`, and what changed at this step."""

    ns: int
    output: ControlOutput
    switched_to: Optional[ControllerConfig] = None    # the configuration anchored here


class ControlStep:
    """The active law, a pending change, and states and commands waiting for each other."""

    def __init__(self, config: ControllerConfig, model: PlantParams,
                 max_waiting: int = MAX_WAITING,
                 lift_limit: Optional[float] = DEFAULT_LIFT_LIMIT):
        self.config, self.model, self.max_waiting = config, model, max_waiting
        self.lift_limit = lift_limit     # the 180 degree handling (error_dynamics.lift_mrp)
        self.law = config.make_law()
        self.previous_x1: Optional[Vec] = None
        self.crossings = 0           # passages of the attitude error through 180 degrees
        self.reanchors = 0           # re-anchors of the law by the lift
        self.pending: Optional[ControllerConfig] = None
        self.states: Dict[int, tuple] = {}          # stamp -> (p, w), waiting for a command
        self.commands: Dict[int, Command] = {}      # stamp -> command, waiting for a state
        self.lost_commands = 0       # states answered with a later command
        self.dropped_states = 0      # states dropped after waiting too long
        self.dropped_commands = 0    # commands never asked for, dropped
        self.nonfinite = 0           # answers not given: the law's output was not finite

    def request(self, config: ControllerConfig) -> bool:
        """
        Make `config` the configuration from the next step on; return True if it re-anchors.

        A new active law, or new values of the active law's own gains, is a fresh law
        re-anchored at the next step; new gains of another law are only kept (for a later
        switch) and a configuration equal to the running one is a no-op: the law runs on.
        """
        if config.kind == self.config.kind and config.gains() == self.config.gains():
            self.config, self.pending = config, None    # the running law is unchanged
            return False
        self.pending = config
        return True

    def target(self) -> ControllerConfig:
        """Return the configuration the next step will run (the pending one, if any)."""
        return self.pending or self.config

    def answer(self, ns: int, p: Vec, w: Vec, command: Command) -> Answer:
        """Return the law's output for the state (p, w) at t = ns against `command`."""
        switched = None
        if self.pending is not None:
            self.config, self.pending = self.pending, None
            self.law = self.config.make_law()           # unanchored: anchors at this step
            switched = self.config
        e = error_state(p, w, command, self.model, self.previous_x1, self.lift_limit)
        if e.reanchor and switched is None:
            self.law.anchor(ns * 1e-9, e)               # the lift fell back: s := 0 here
        out = self.law.output(ns * 1e-9, e, self.model)
        if not all(map(math.isfinite, out.u + out.x1 + out.s)):
            self.nonfinite += 1
            return None
        self.previous_x1 = e.x1
        self.crossings += e.crossed
        self.reanchors += e.reanchor and switched is None
        return Answer(ns, out, switched)

    def add_state(self, ns: int, p: Vec, w: Vec) -> List[Answer]:
        """Take a state; return the answers now possible, oldest first."""
        if self._admit(self.states, ns, (p, w)):
            self.dropped_states += 1
        return self._answer_ready()

    def add_command(self, ns: int, command: Command) -> List[Answer]:
        """Take a command; return the answers now possible, oldest first."""
        if self._admit(self.commands, ns, command):
            self.dropped_commands += 1
        return self._answer_ready()

    def _admit(self, table: dict, ns: int, value) -> bool:
        """Put an entry in `table`; return True if one was dropped to bound it."""
        table[ns] = value
        if len(table) <= self.max_waiting:
            return False
        # The entry farthest in time from ns is the oldest or the newest: two scans of the
        # keys at C speed (min, max), no Python key function called per entry.
        oldest, newest = min(table), max(table)
        del table[oldest if ns - oldest >= newest - ns else newest]
        return True

    def _answer_ready(self) -> List[Answer]:
        answers = []
        while self.states:
            ns = min(self.states)
            command = self.commands.get(ns)
            if command is None:
                later = [k for k in self.commands if k > ns]
                if not later:
                    break                        # its command is on the way
                self.lost_commands += 1
                command = self.commands[min(later)]
            answer = self.answer(ns, *self.states.pop(ns), command)
            if answer is not None:
                answers.append(answer)
            for old in [k for k in self.commands if k < ns]:
                del self.commands[old]
        return answers
