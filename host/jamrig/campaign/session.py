"""Session: the scripted API — connect to a backend, configure, run cycles, record them."""

from __future__ import annotations

import datetime as dt
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from jamrig import __version__
from jamrig.backends import open_backend
from jamrig.campaign.config import Campaign, CampaignError, parse_campaign
from jamrig.campaign.control import RunControl
from jamrig.campaign.plan import PlannedCycle, plan_to_json
from jamrig.device import DeviceInfo
from jamrig.link.faults import FaultSpec
from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.recording import CycleData, RecordingWriter, RunMeta
from jamrig.rigs.base import CycleInterrupted, RawCycle, Rig
from jamrig.samples import Calib, to_physical

DEFAULT_CAMPAIGN = 'name = "scripted"\n'


def now_iso() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


def device_config(c: Campaign, sample_rate_hz: int | None = None) -> m.DeviceConfig:
    cal, va, acq = c.calibration, c.vacuum, c.acquisition
    return contract.from_physical(
        m.DeviceConfig,
        steps_per_mm=cal.steps_per_mm,
        max_speed_um_s=cal.max_speed_mm_s,
        accel_um_s2=cal.accel_mm_s2,
        travel_um=cal.travel_mm,
        home_speed_um_s=cal.home_speed_mm_s,
        max_vacuum_pa=va.trip_kpa,
        pressure_tolerance_pa=va.tolerance_kpa,
        pressure_timeout_ms=va.timeout_s,
        heartbeat_timeout_ms=acq.heartbeat_timeout_s,
        sample_rate_hz=sample_rate_hz if sample_rate_hz is not None else acq.sample_rate_hz,
        load_counts_per_n=cal.load_counts_per_n,
        load_rated_n=cal.load_rated_n,
        hx711_rate_hz=acq.hx711_rate_hz,
    )


@dataclass(frozen=True)
class CycleOptions:
    """Per-cycle overrides of the campaign's motion and vacuum settings."""

    lift_speed_mm_s: float | None = None
    down_speed_mm_s: float | None = None
    settle_s: float | None = None
    conditioning: bool = True


def cycle_params(c: Campaign, setpoint_kpa: float, cycle_id: int, opts: CycleOptions) -> m.CycleParams:
    mo, va = c.motion, c.vacuum
    return contract.from_physical(
        m.CycleParams,
        target_vacuum_pa=setpoint_kpa,
        down_speed_um_s=opts.down_speed_mm_s or mo.down_speed_mm_s,
        lift_speed_um_s=opts.lift_speed_mm_s or mo.lift_speed_mm_s,
        approach_travel_um=mo.approach_travel_mm,
        lift_travel_um=mo.lift_travel_mm,
        settle_ms=va.settle_s if opts.settle_s is None else opts.settle_s,
        conditioning_pa=va.conditioning_kpa,
        conditioning_pulses=va.conditioning_pulses if opts.conditioning else 0,
        reapply_count=va.reapply_count,
        cycle_id=cycle_id & 0xFFFF,
    )


def check_device_limits(campaign: Campaign, info: DeviceInfo) -> None:
    """The campaign against the limits the handshake reported, before anything moves."""
    where = f"campaign for this device ({info.device_kind} {info.firmware_version})"
    errors = []
    try:
        parse_campaign(campaign.source_text, where, device_max_vacuum_kpa=info.max_vacuum_kpa, require_plan=False)
    except CampaignError as exc:
        errors += exc.errors
    if campaign.motion.approach_travel_mm > info.travel_mm:
        errors.append(f"motion.approach_travel_mm = {campaign.motion.approach_travel_mm:g}: beyond the device's "
                      f"travel, allowed 0 to {info.travel_mm:g} mm")
    if campaign.acquisition.sample_rate_hz > info.max_sample_rate_hz:
        errors.append(f"acquisition.sample_rate_hz = {campaign.acquisition.sample_rate_hz}: above the device's "
                      f"maximum, allowed 1 to {info.max_sample_rate_hz} Hz")
    if errors:
        raise CampaignError(where, errors)


class Session:
    """A connected, configured rig (any `jamrig.rigs.Rig`). Use as a context manager; `close()` leaves it safe.

    >>> with Session.connect("sim", campaign) as s:          # doctest: +SKIP
    ...     cycle = s.run_cycle(40.0)
    ...     print(cycle.peak_force_n)
    """

    def __init__(self, rig: Rig, campaign: Campaign, control: RunControl | None = None) -> None:
        self.rig = rig
        self.campaign = campaign
        self.control = control or RunControl()
        self.info: DeviceInfo | None = None
        self.config: m.DeviceConfig | None = None
        self.writer: RecordingWriter | None = None
        self.on_phase: Any = None
        self.on_rows: Any = None
        self._cycle_counter = 0
        self._scripted = False  # a recording without a plan: the plan recorded is what ran
        self._ran: list[dict] = []

    @classmethod
    def connect(cls, backend: str = "sim", campaign: Campaign | str | Path | None = None, *, port: str | None = None,
                baudrate: int = 115200, effects: Any = None, seed: int = 0, realtime: bool = False,
                control: RunControl | None = None, link_faults: FaultSpec | None = None) -> Session:
        """Opens the backend by name (jamrig.backends), then `open`."""
        if campaign is None:
            campaign = parse_campaign(DEFAULT_CAMPAIGN, require_plan=False)
        elif not isinstance(campaign, Campaign):
            from jamrig.campaign.config import load_campaign

            campaign = load_campaign(campaign)
        rig = open_backend(backend, campaign, port=port, baudrate=baudrate, effects=effects, seed=seed,
                           realtime=realtime, link_faults=link_faults)
        return cls.open(rig, campaign, control)

    @classmethod
    def open(cls, rig: Rig, campaign: Campaign, control: RunControl | None = None) -> Session:
        """A session on an opened rig: handshake, the campaign against the device's limits, configuration."""
        s = cls(rig, campaign, control)
        try:
            check_device_limits(campaign, s.handshake())
            s.configure()
        except Exception:
            s.close()
            raise
        return s

    def handshake(self) -> DeviceInfo:
        """Connects to the rig: its identity and limits (`info`)."""
        self.info = self.rig.connect()
        return self.info

    def configure(self, sample_rate_hz: int | None = None) -> m.DeviceConfig:
        """Puts the campaign's device configuration in force (another sample rate if given); returns what the
        device holds."""
        assert self.info is not None
        cfg = device_config(self.campaign, sample_rate_hz)
        if cfg.sample_rate_hz > self.info.max_sample_rate_hz:
            raise ValueError(f"sample rate {cfg.sample_rate_hz} Hz: above the device maximum of "
                             f"{self.info.max_sample_rate_hz} Hz")
        self.config = self.rig.configure(cfg)
        return self.config

    @property
    def calib(self) -> Calib:
        assert self.config is not None
        return Calib.of(self.config)

    # ------------------------------------------------------------------ recording

    def open_recording(self, path: str | Path, plan: list[PlannedCycle] | None = None, order_seed: int = -1, *,
                       resume: bool = False) -> None:
        """Creates the recording file; every later cycle is added to it, and leaving the session ends it with a
        reason (`ended`). Without a `plan` (a script), the plan recorded is the cycles the script ran.

        resume=True continues an existing file (created if missing): on the device it was made on, its cycle
        numbering carried on, a journal left by a killed run recovered as an interrupted cycle.
        """
        assert self.info is not None and self.config is not None
        p = Path(path)
        self._scripted = plan is None
        if p.exists() and resume:
            self.writer = self._continue_recording(p)
            return
        if p.exists():
            raise FileExistsError(f"{p} exists: open_recording({str(p)!r}, resume=True) adds this session's cycles "
                                  "to it; or choose another path")
        writer = RecordingWriter(p)
        writer.create(self.run_meta(plan or [], order_seed), self.rig.link_counters())
        writer.log([{"kind": "start", "time": now_iso(), "backend": self.rig.name}])
        self.writer = writer

    def _continue_recording(self, path: Path) -> RecordingWriter:
        from jamrig.campaign.runner import check_same_device, recover_journal
        from jamrig.recording import read_recording

        assert self.info is not None
        rec = read_recording(path, traces=False)
        check_same_device(rec, self.info, switch_backend=False)
        writer = RecordingWriter(path)
        writer.continue_run()
        done = rec.completed_plan_indices()
        recovered = recover_journal(writer, self.calib, done)
        if recovered is not None:
            writer.add_cycle(recovered, run_events=[{"kind": "journal_recovered", "time": now_iso(),
                                                     "plan_index": recovered.plan_index}])
        self._ran = [dict(p) for p in rec.plan]
        self._cycle_counter = max([int(p["index"]) for p in rec.plan] + [c.plan_index for c in rec.cycles] + [0])
        writer.finish("running", run_events=[{"kind": "resume", "time": now_iso(), "completed": len(done)}])
        return writer

    def finish(self, ended: str = "complete") -> None:
        """Ends the recording with `ended` (complete, stopped, aborted, interrupted: <reason>); once."""
        w = self.writer
        if w is None or w.ended is not None:
            return
        plan = json.dumps(self._ran) if self._scripted else None
        w.finish(ended, self.rig.link_counters(), [{"kind": "end", "time": now_iso(), "ended": ended}], plan=plan)

    def run_meta(self, plan: list[PlannedCycle], order_seed: int) -> RunMeta:
        """The recording's root attributes for this device, campaign and plan."""
        assert self.info is not None and self.config is not None
        return RunMeta(
            created=now_iso(), host_version=__version__, firmware_version=self.info.firmware_version,
            protocol_schema_hash=f"0x{self.info.schema_hash:08X}", device_kind=self.info.device_kind,
            backend=self.rig.name, campaign_toml=self.campaign.source_text, campaign_name=self.campaign.name,
            order_seed=order_seed, calibration=json.dumps(asdict(self.config)),
            plan=json.dumps(plan_to_json(plan)),
            port=self.rig.url if self.rig.name in ("serial", "replay") else "", baudrate=self.rig.baudrate,
        )

    # ------------------------------------------------------------------ cycles

    def run_cycle(self, setpoint_kpa: float, repeat: int = 1, *, plan_index: int | None = None,
                  options: CycleOptions | None = None) -> CycleData:
        """Runs one six-phase cycle and returns it with its peak force (recorded if a file is open).

        Raises CycleInterrupted (after recording the partial cycle) when the cycle is aborted,
        faulted or the link is lost; the rig is then in the safe state.
        """
        if self.info is not None and setpoint_kpa > self.info.max_vacuum_kpa:
            raise ValueError(f"setpoint {setpoint_kpa:g} kPa above the device maximum {self.info.max_vacuum_kpa:g} kPa")
        self._cycle_counter += 1
        index = plan_index if plan_index is not None else self._cycle_counter
        if self._scripted and all(p["index"] != index for p in self._ran):
            self._ran.append({"index": index, "setpoint_kpa": float(setpoint_kpa), "repeat": int(repeat)})
        params = cycle_params(self.campaign, setpoint_kpa, index, options or CycleOptions())
        started = now_iso()
        if self.writer is not None:
            self.writer.begin_journal(index, setpoint_kpa, repeat, started)
        try:
            raw = self.rig.run_cycle(params, self.control, self.on_phase, self._journal_rows)
        except CycleInterrupted as exc:
            raw = exc.raw or RawCycle()
            cycle = self._make_cycle(raw, index, setpoint_kpa, repeat, started, exc.status, exc.fault, params)
            if self.writer is not None:
                self.writer.add_cycle(cycle, self.rig.link_counters(),
                                      [{"kind": "cycle_" + exc.status, "time": now_iso(), "plan_index": index,
                                        "reason": exc.reason}])
            exc.cycle = cycle  # type: ignore[attr-defined]
            raise exc from None
        cycle = self._make_cycle(raw, index, setpoint_kpa, repeat, started, "complete", "none", params)
        if self.writer is not None:
            self.writer.add_cycle(cycle, self.rig.link_counters())
        return cycle

    def _journal_rows(self, rows: list) -> None:
        if self.writer is not None:
            self.writer.journal_samples(rows)
        if self.on_rows is not None:
            self.on_rows(rows)

    def _make_cycle(self, raw: RawCycle, index: int, setpoint_kpa: float, repeat: int, started: str,
                    status: str, fault: str, params: m.CycleParams) -> CycleData:
        from jamrig_analysis.peaks import extract_peak
        from jamrig_analysis.quality import judge_cycle

        t0 = raw.t0_us if raw.t0_us is not None else (raw.rows[0][1] if raw.rows else 0)
        traces = to_physical(raw.rows, t0, self.calib)
        cycle = CycleData(plan_index=index, setpoint_kpa=setpoint_kpa, repeat=repeat, status=status,
                          started=started, fault=fault, samples_lost=raw.samples_lost, traces=traces,
                          events=raw.events, cycle_params=asdict(params), ran_on=self.ran_on())
        if raw.result is not None:
            cycle.firmware_peak_force_n = raw.result.peak_counts / self.calib.load_counts_per_n
        if status == "complete":
            cycle.quality = judge_cycle(traces["t_s"], traces["phase"], raw.samples_lost, recorded=True).text
        if status == "complete" and np.any(traces["phase"] == m.Phase.LIFT):
            peak = extract_peak(traces["t_s"], traces["position_mm"], traces["force_n"], traces["phase"])
            cycle.peak_force_n = peak.peak_force_n
            cycle.peak_position_mm = peak.peak_position_mm
            cycle.release_displacement_mm = peak.release_displacement_mm
        return cycle

    def ran_on(self) -> dict[str, str]:
        """What a cycle runs on: the backend and the device's own identity from its handshake."""
        info = self.info
        return {
            "backend": self.rig.name,
            "device_kind": info.device_kind if info is not None else "",
            "firmware_version": info.firmware_version if info is not None else "",
            "schema_hash": f"0x{info.schema_hash:08X}" if info is not None else "",
        }

    # ------------------------------------------------------------------ shutdown

    def close(self, ended: str = "complete") -> None:
        """Ends an open recording (unless the runner did) with `ended`, leaves the rig safe and releases it."""
        try:
            self.finish(ended)
        finally:
            self.rig.close()

    def __enter__(self) -> Session:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: object) -> None:
        if exc_type is None:
            self.close()
        elif issubclass(exc_type, KeyboardInterrupt):
            self.close("aborted")
        else:
            self.close(f"interrupted: {exc_type.__name__}: {exc}")
