"""ReplayRig: a recording played back as a rig, without the jamrig protocol.

Each RUN_CYCLE is answered with the recording's next complete cycle at that setpoint (in repeat order): its
raw samples, events and counted losses, under the configuration they were recorded with. It lets a campaign,
the live view or an analysis run on data that was measured elsewhere, and shows what a backend that does not
speak the jamrig protocol needs to provide.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict, deque
from collections.abc import Callable
from pathlib import Path

import numpy as np

from jamrig.campaign.control import RunControl
from jamrig.device import DeviceInfo
from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.recording import CycleData, RecordingError, read_recording
from jamrig.rigs.base import CycleInterrupted, RawCycle
from jamrig.samples import RAW_COLUMNS

CHUNK = 64  # samples handed to on_rows at a time, as a stream would


class ReplayRig:
    name = "replay"
    baudrate = 0
    sim = None

    def __init__(self, path: str | Path) -> None:
        self.url = str(path)
        rec = read_recording(path)
        try:
            self._config = m.DeviceConfig(**json.loads(str(rec.attrs["calibration"])))
        except (KeyError, TypeError, ValueError) as exc:
            raise RecordingError(f"{path}: no usable device configuration to replay under ({exc})") from None
        self._attrs = rec.attrs
        self._left: dict[float, deque[CycleData]] = defaultdict(deque)
        for c in sorted(rec.complete(), key=lambda c: (c.repeat, c.plan_index)):
            self._left[round(float(c.setpoint_kpa), 3)].append(c)
        self._open = True

    def connect(self) -> DeviceInfo:
        a = self._attrs
        return DeviceInfo(
            protocol_version=m.PROTOCOL_VERSION,
            schema_hash=int(str(a.get("protocol_schema_hash", "0x0")), 16),
            firmware_version=str(a.get("firmware_version", "")),
            device_kind=str(a.get("device_kind", "")),
            build_flags=0,
            max_vacuum_kpa=contract.DEVICE.max_vacuum_pa * 1e-3,
            travel_mm=contract.physical(self._config, "travel_um"),
            max_sample_rate_hz=max(int(self._config.sample_rate_hz), 1),
            samples_per_frame=contract.DEVICE.samples_per_frame,
        )

    def configure(self, config: m.DeviceConfig) -> m.DeviceConfig:
        """The recorded samples are in the units of the configuration they were taken under: that one holds."""
        return self._config

    def run_cycle(self, params: m.CycleParams, control: RunControl, on_phase: Callable[[int], None] | None,
                  on_rows: Callable[[list], None] | None) -> RawCycle:
        setpoint_kpa = contract.physical(params, "target_vacuum_pa")
        left = self._left.get(round(setpoint_kpa, 3))
        if not left:
            exc = CycleInterrupted("interrupted", f"{self.url} holds no further complete cycle at "
                                                  f"{setpoint_kpa:g} kPa to replay")
            exc.raw = RawCycle()
            raise exc
        cycle = left.popleft()
        rows = _raw_rows(cycle)
        raw = RawCycle(events=list(cycle.events), t0_us=0, samples_lost=cycle.samples_lost)
        last_phase = 0
        for i in range(0, len(rows), CHUNK):
            if control.abort_requested.is_set():
                exc = CycleInterrupted("aborted", "cycle aborted", "aborted")
                exc.raw = raw
                raise exc
            chunk = rows[i:i + CHUNK]
            for row in chunk:
                phase = row[RAW_COLUMNS.index("phase")]
                if phase != last_phase and on_phase is not None:
                    on_phase(phase)
                last_phase = phase
            raw.rows.extend(chunk)
            if on_rows is not None:
                on_rows(chunk)
        if math.isfinite(cycle.firmware_peak_force_n):
            raw.result = m.CycleResult(
                cycle_id=params.cycle_id, status=m.CycleStatus.COMPLETE, fault=m.FaultCode.NONE,
                peak_counts=round(cycle.firmware_peak_force_n * self._config.load_counts_per_n))
        return raw

    def status(self) -> m.Status:
        return m.Status(state=m.State.IDLE, flags=m.Flag.VENT_OPEN)

    def safe_state(self) -> None:
        """Nothing moves in a replay."""

    def clear_fault(self) -> None:
        """A replay holds no fault."""

    def link_counters(self) -> dict[str, int]:
        return {}

    @property
    def alive(self) -> bool:
        return self._open

    def close(self) -> None:
        self._open = False


def _raw_rows(cycle: CycleData) -> list[tuple[int, ...]]:
    """The cycle's samples as raw rows, its time from the recorded seconds (device clock from 0)."""
    tr = cycle.traces
    cols = {name: np.asarray(tr[name], dtype=np.int64) for name in RAW_COLUMNS if name in tr}
    cols["t_us"] = np.round(np.asarray(tr["t_s"]) / m.Sample.UNITS["t_us"][1]).astype(np.int64)
    table = np.column_stack([cols[name] for name in RAW_COLUMNS])
    return [tuple(int(v) for v in row) for row in table]
