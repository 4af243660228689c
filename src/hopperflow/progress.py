"""Progress display for long runs (rich): simulated time, particles left, speed."""

from __future__ import annotations

from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn


class RunProgress:
    """Context manager; ``update(phase, time, end, particles, rate)`` is called by engines."""

    def __init__(self, label: str = "", disable: bool = False):
        self.label = label
        self._p = Progress(
            TextColumn("[bold]{task.fields[phase]:<9}"),
            BarColumn(),
            TextColumn("t = {task.completed:.2f} / {task.total:.2f} s"),
            TextColumn("· {task.fields[particles]} particles in hopper"),
            TextColumn("· {task.fields[rate]:.3g} particle-steps/s"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            disable=disable,
            transient=False,
        )
        self._task = None
        self._phase = None

    def __enter__(self):
        self._p.__enter__()
        return self

    def __exit__(self, *exc):
        return self._p.__exit__(*exc)

    def update(self, *, phase: str, time: float, end: float, particles: int, rate: float) -> None:
        if phase != self._phase:
            self._task = self._p.add_task(self.label, total=max(end, 1e-12), phase=phase,
                                          particles=particles, rate=rate)
            self._phase = phase
        self._p.update(self._task, completed=min(max(time, 0.0), end), total=end, particles=particles, rate=rate)
