"""In-memory form of what a recording holds: run metadata and cycles with their traces."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SCHEMA = "jamrig-recording/1"

# dataset name: (dtype, unit)
TRACE_COLUMNS: dict[str, tuple[str, str]] = {
    "t_s": ("f8", "s"),
    "position_mm": ("f8", "mm"),
    "pressure_kpa": ("f8", "kPa"),
    "force_n": ("f8", "N"),
    "phase": ("u1", "1"),
    "load_counts": ("i4", "count"),
    "position_steps": ("i4", "step"),
    "vacuum_pa": ("i4", "Pa"),
    "sample_counter": ("u4", "1"),
    "flags": ("u1", "1"),
}


@dataclass
class RunMeta:
    """Root attributes of a recording."""

    created: str
    host_version: str
    firmware_version: str
    protocol_schema_hash: str
    device_kind: str
    backend: str
    campaign_toml: str
    campaign_name: str
    order_seed: int
    calibration: str  # JSON
    plan: str  # JSON
    ended: str = "running"
    port: str = ""  # the serial port of --backend serial, the played-back file of replay (empty otherwise)
    baudrate: int = 115200


@dataclass
class CycleData:
    """One cycle: identity, outcome and the samples (columns of TRACE_COLUMNS)."""

    plan_index: int
    setpoint_kpa: float
    repeat: int
    status: str  # complete, aborted, faulted, interrupted
    started: str
    fault: str = "none"
    peak_force_n: float = float("nan")
    peak_position_mm: float = float("nan")
    release_displacement_mm: float = float("nan")
    firmware_peak_force_n: float = float("nan")
    samples_lost: int = 0
    traces: dict[str, np.ndarray] = field(default_factory=dict)
    events: list[dict] = field(default_factory=list)
    cycle_params: dict[str, int] = field(default_factory=dict)  # the RUN_CYCLE parameters sent (wire units)
    ran_on: dict[str, str] = field(default_factory=dict)  # backend, device_kind, firmware_version, schema_hash
    quality: str = ""  # the verdict when it was recorded (jamrig_analysis.quality): good, flagged: ..., excluded: ...

    def __post_init__(self) -> None:
        for name, (dtype, _) in TRACE_COLUMNS.items():
            self.traces[name] = np.asarray(self.traces.get(name, np.empty(0)), dtype=dtype)
        lengths = {len(v) for v in self.traces.values()}
        if len(lengths) > 1:
            raise ValueError(f"cycle {self.plan_index}: trace columns differ in length {sorted(lengths)}")

    @property
    def n_samples(self) -> int:
        return len(self.traces["t_s"])
