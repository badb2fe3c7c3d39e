"""Which steps of a network can fire from a combination of machine states.

A step can fire only where every member machine is in its source state.  :class:`StepIndex`
files each step under its first member's source state (with the other members' sources to
check), so the candidates of a combination are found without scanning every step; the answer
per combination is cached.  The engine's tick and the any-mode explorer share it.
"""

from __future__ import annotations

from .model import Network, Step
from .types import Value

__all__ = ["StepIndex"]


class StepIndex:
    """The steps whose every member's source state is current, by combination of states.

    Args:
        network: the network whose steps are indexed.
        max_cached: at most this many combinations are cached (None: all — a network's state
            combinations are finite; the explorers bound it for huge products).

    Attributes:
        cache: combination of the machines' states -> its candidates, in firing order (read
            directly by the engine's round, the hot path).
    """

    __slots__ = ("_by_source", "_sourceless", "cache", "max_cached", "n")

    def __init__(self, network: Network, max_cached: int | None = None) -> None:
        self.n = len(network.machines)
        self.max_cached = max_cached
        self.cache: dict[tuple[Value, ...], tuple[Step, ...]] = {}
        self._by_source: list[dict[Value, list[tuple[Step, tuple[tuple[int, Value], ...]]]]]
        self._by_source = [{} for _ in network.machines]  # per machine: source state -> steps
        for step in network.steps:  # each under its first member's source, with the others'
            if step.sources:
                (slot, source), *rest = step.sources
                self._by_source[slot].setdefault(source, []).append((step, tuple(rest)))
        self._sourceless = tuple(s for s in network.steps if not s.sources)

    def candidates(self, key: tuple[Value, ...]) -> tuple[Step, ...]:
        """The candidates where the machines are in the states ``key`` (one per machine, in
        the network's order), sorted by step id (the firing order)."""
        found = self.cache.get(key)
        if found is not None:
            return found
        steps = list(self._sourceless)
        for table, state in zip(self._by_source, key, strict=True):
            for step, rest in table.get(state, ()):
                for j, src in rest:  # the other members' sources
                    if key[j] != src:
                        break
                else:
                    steps.append(step)
        steps.sort(key=_step_id)
        out = tuple(steps)
        if self.max_cached is None or len(self.cache) < self.max_cached:
            self.cache[key] = out
        return out


def _step_id(step: Step) -> int:
    return step.id
