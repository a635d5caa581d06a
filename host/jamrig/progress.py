"""Terminal progress (tqdm): campaigns (setpoint, repeat, phase, elapsed/ETA, last peak) and commands made of steps."""

from __future__ import annotations

import sys

from tqdm import tqdm

from jamrig.campaign.runner import Progress
from jamrig.protocol import messages as m


class TerminalProgress:
    """Callable for `run_campaign(on_progress=...)`; quiet when stderr is not a terminal unless forced."""

    def __init__(self, total: int, enabled: bool | None = None) -> None:
        self.bar = tqdm(total=total, unit="cycle", dynamic_ncols=True, file=sys.stderr,
                        disable=not (sys.stderr.isatty() if enabled is None else enabled),
                        bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}] {postfix}")

    def __call__(self, p: Progress) -> None:
        if p.done > self.bar.n:
            self.bar.update(p.done - self.bar.n)
        try:
            phase = m.Phase(p.phase).name.lower()
        except ValueError:
            phase = str(p.phase)
        peak = "-" if p.last_peak_force_n != p.last_peak_force_n else f"{p.last_peak_force_n:.2f} N"
        self.bar.set_postfix_str(f"{p.setpoint_kpa:g} kPa #{p.repeat} {p.phase}:{phase} last peak {peak}")

    def close(self) -> None:
        self.bar.close()


class StepProgress:
    """A command's named steps as a line on stderr (`analyze: figures (2/3 done) [00:01<00:00]`); quiet when stderr
    is not a terminal unless forced. Call it with each step's name as the step starts."""

    def __init__(self, command: str, steps: int, enabled: bool | None = None) -> None:
        self.command = command
        self.bar = tqdm(total=steps, dynamic_ncols=True, file=sys.stderr, desc=command, leave=False,
                        disable=not (sys.stderr.isatty() if enabled is None else enabled),
                        bar_format="{desc} ({n_fmt}/{total_fmt} done) [{elapsed}<{remaining}]")
        self._started = False

    def __call__(self, step: str) -> None:
        if self._started:
            self.bar.update(1)
        self._started = True
        self.bar.set_description_str(f"{self.command}: {step}")

    def close(self) -> None:
        if self._started:
            self.bar.update(1)
        self.bar.close()

