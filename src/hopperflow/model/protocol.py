"""The protocol as phases, and the reporters with their intervals (as HOOMD's operations on
triggers): data that each engine runs its own way — the native driver step by step, the LAMMPS
deck as commands (insertion waves, ``run … upto`` segments with the same stop rules: engines/lammps/deck.py ``STOP_RULES``).

Phases, in order: :class:`Fill` (insert in waves and settle with the bottom cap closed; may end
early below a kinetic energy per particle), :class:`Release` (the cap opens, the clock restarts
at 0), :class:`Discharge` (until ``run_time`` or a :class:`StopRule`). Reporters: the time series
(every ``output.sample_interval`` simulated s), snapshots (``output.snapshot_interval``),
checkpoints (``output.checkpoint_interval`` wall-clock s) and progress (every row).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Fill:
    """Insert in waves and settle with the cap closed: nominally ``duration`` s, at most ``cap``
    s (``protocol.max_fill_time``, default 3 × fill_time), ending early or late by the settle
    rule (:func:`hopperflow.measure.bed.fill_may_end`)."""

    duration: float  # s (0: start from a given bed)
    insertion_interval: float | str  # s or "auto"
    insertion_packing: float  # solid fraction of an insertion wave, 1
    settle_kinetic_energy: float | None  # J per particle (None: the default threshold)
    cap: float = 0.0  # the longest fill, s (0: start from a given bed)
    seed: int = 0  # the insertion's random stream


@dataclass(frozen=True)
class Release:
    """The bottom cap opens; the clock restarts at 0."""


@dataclass(frozen=True)
class StopRule:
    """``empty``: nothing left above the pipe exit; ``no_flow``: nothing discharged for
    ``window`` s."""

    reason: str
    window: float | None = None

    def met(self, time: float, in_hopper: int, last_discharge_time: float) -> bool:
        if self.reason == "empty":
            return in_hopper == 0
        if self.reason == "no_flow":
            assert self.window is not None, "a no_flow stop rule needs its window"
            return time - last_discharge_time >= self.window
        raise ValueError(f"unknown stop rule {self.reason!r}")


@dataclass(frozen=True)
class Discharge:
    run_time: float  # s
    stop_rules: tuple[StopRule, ...]

    def stop_reason(self, time: float, in_hopper: int, last_discharge_time: float) -> str:
        """The first rule met (in order: empty, no_flow), or ""."""
        for rule in self.stop_rules:
            if rule.met(time, in_hopper, last_discharge_time):
                return rule.reason
        return ""


@dataclass(frozen=True)
class Reporter:
    name: str  # timeseries | snapshots | checkpoint | progress
    interval: float | None  # None: off
    clock: str  # "simulated" (s of simulated time) or "wall" (s of wall-clock time)

    def every_steps(self, dt: float) -> int:
        """A simulated-clock reporter's interval in steps of ``dt`` s (at least 1)."""
        if self.clock != "simulated" or self.interval is None:
            raise ValueError(f"reporter {self.name!r} has no interval in simulated time")
        return max(1, int(round(self.interval / dt)))


def phases(s, *, from_bed: bool = False) -> tuple:
    """The scenario's protocol as (Fill, Release, Discharge)."""
    p = s.protocol
    rules = []
    if p.stop_when_empty:
        rules.append(StopRule("empty"))
    if p.clog_time is not None:
        rules.append(StopRule("no_flow", p.clog_time))
    fill = Fill(
        0.0 if from_bed else p.fill_time,
        p.insertion_interval,
        p.insertion_packing,
        p.settle_kinetic_energy,
        0.0 if from_bed else p.fill_cap,
        p.seed,
    )
    return fill, Release(), Discharge(p.run_time, tuple(rules))


def reporter(s, name: str) -> Reporter:
    """The reporter ``name`` of :func:`reporters`."""
    for r in reporters(s):
        if r.name == name:
            return r
    raise KeyError(f"no reporter {name!r}")


def reporters(s) -> tuple[Reporter, ...]:
    o = s.output
    return (
        Reporter("timeseries", o.sample_interval, "simulated"),
        Reporter("snapshots", o.snapshot_interval, "simulated"),
        Reporter("checkpoint", o.checkpoint_interval, "wall"),
        Reporter("progress", o.sample_interval, "simulated"),
    )
