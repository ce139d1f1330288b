"""
Back-pressure for lockstep: the loop runs at most `window` steps ahead of its slowest listener.

A lockstep run is a simulation, so nothing forces it to outrun what records it. Each listener
that must see every sample (a recorder, the run monitor) reports how far it has taken the
per-step topics (the stamp of the newest step it holds on every one of them); the plant
publishes the state of step k only while k is within `window` steps of every report. The
writers keep more than `window` samples of each topic (`ros.qos.HISTORY`), so no sample a
listener has not taken can leave a writer's history: nothing is lost, whatever the load.

A listener that has left (its node is gone from the graph) no longer holds the loop back; one
that is only slow or stopped does, until it leaves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Iterable, Optional, Tuple


@dataclass
class Listener:
    """What one listener has reported: the newest step it holds [ns of sim time]."""

    newest_ns: int
    reports: int = 1


class ProgressWindow:
    """
    The listeners' reports and the rule the lockstep plant steps by.

    `window_ns` is the largest lead of the loop over a listener [ns of sim time]; 0 or less
    turns the rule off (every step allowed), as in real time, where the loop never waits.
    """

    def __init__(self, window_ns: int):
        self.window_ns = window_ns
        self.listeners: Dict[str, Listener] = {}

    def report(self, name: str, newest_ns: int) -> None:
        """Note that listener `name` holds every per-step sample up to `newest_ns`."""
        listener = self.listeners.get(name)
        if listener is None:
            self.listeners[name] = Listener(newest_ns)
        else:
            # Reports may arrive out of order: progress never goes back.
            listener.newest_ns = max(listener.newest_ns, newest_ns)
            listener.reports += 1

    def keep_only(self, present: Iterable[str]) -> Tuple[str, ...]:
        """Forget the listeners not in `present` (gone from the graph); return their names."""
        present = set(present)
        gone = tuple(name for name in self.listeners if name not in present)
        for name in gone:
            del self.listeners[name]
        return gone

    def allows(self, ns: int) -> bool:
        """Return True if the step stamped `ns` is within the window of every listener."""
        if self.window_ns <= 0:
            return True
        return all(ns - listener.newest_ns <= self.window_ns
                   for listener in self.listeners.values())

    def slowest(self) -> Optional[Tuple[str, int]]:
        """Return (name, newest_ns) of the listener furthest behind, None if there is none."""
        if not self.listeners:
            return None
        name = min(self.listeners, key=lambda n: self.listeners[n].newest_ns)
        return name, self.listeners[name].newest_ns


def newest_common_ns(newest: Iterable[int]) -> Optional[int]:
    """
    Return the progress a listener reports: the newest step it holds on *every* topic.

    `newest` holds the newest stamp taken on each per-step topic that has a publisher (-1 for
    one that has delivered nothing yet). None when there is no such topic: a listener that
    reads none of the loop's topics reports nothing and holds nothing back.
    """
    return min(newest, default=None)
