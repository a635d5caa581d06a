"""Runs a whole campaign into a recording: plan, progress, Ctrl-C semantics, interruption and resume."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from jamrig.backends import BACKENDS
from jamrig.campaign.config import Campaign, load_campaign, parse_campaign
from jamrig.campaign.control import RunControl
from jamrig.campaign.plan import PlannedCycle, make_plan
from jamrig.campaign.session import Session, now_iso
from jamrig.device import DeviceInfo
from jamrig.link import LinkError
from jamrig.link.faults import FaultSpec
from jamrig.recording import CycleData, Recording, RecordingWriter, read_recording
from jamrig.recording.writer import read_journal
from jamrig.rigs.base import CycleInterrupted
from jamrig.samples import Calib, to_physical


@dataclass
class Progress:
    """What a progress display shows; the runner updates it and calls `on_progress`."""

    total: int
    done: int = 0
    setpoint_kpa: float = float("nan")
    repeat: int = 0
    phase: int = 0
    last_peak_force_n: float = float("nan")
    started_s: float = field(default_factory=time.monotonic)

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self.started_s

    @property
    def eta_s(self) -> float:
        return float("nan") if self.done == 0 else self.elapsed_s / self.done * (self.total - self.done)


@dataclass
class RunResult:
    path: Path
    ended: str
    cycles: list[CycleData]
    link: dict[str, float]
    sim_truth: Any = None  # the simulated rig's true values per cycle (sim backend only)


def recover_journal(writer: RecordingWriter, calib: Calib, done: set[int]) -> CycleData | None:
    """A journal left by a killed run becomes an `interrupted` cycle (never merged with the repeat).

    A journal of a cycle that is already in the file (killed between commit and journal removal)
    holds nothing new and is dropped.
    """
    found = read_journal(writer.journal_path)
    if found is None or int(found[0]["plan_index"]) in done:
        writer.discard_journal()
        return None
    head, rows = found
    arr = [tuple(int(x) for x in r) for r in rows.tolist()]
    t0 = arr[0][1] if arr else 0
    return CycleData(plan_index=int(head["plan_index"]), setpoint_kpa=float(head["setpoint_kpa"]),
                     repeat=int(head["repeat"]), status="interrupted", started=str(head["started"]),
                     fault="none", traces=to_physical(arr, t0, calib),
                     events=[{"kind": "journal_recovered", "samples": len(arr)}])


class ResumeError(RuntimeError):
    """A recording cannot be resumed as asked (another backend or device than it was recorded on)."""


def resume_connection(rec: Recording, backend: str | None, port: str | None, baudrate: int | None,
                      switch_backend: bool) -> tuple[str, str | None, int]:
    """The backend, port and baud rate a resume reconnects to: the recording's own unless the caller names
    others; another backend than the recorded one only with switch_backend."""
    recorded = str(rec.attrs.get("backend", ""))
    if recorded not in BACKENDS:
        raise ResumeError(f"{rec.path}: recorded with backend {recorded!r}, which cannot be resumed "
                          f"(one of {', '.join(BACKENDS)})")
    chosen = backend or recorded
    if chosen != recorded and not switch_backend:
        raise ResumeError(
            f"{rec.path} was recorded on --backend {recorded}; resuming on --backend {chosen} would put "
            f"{chosen} data into a {recorded} recording. Resume without --backend (it reconnects to {recorded}), "
            f"or pass --switch-backend to do it anyway (each cycle records the device it ran on)")
    rec_port = str(rec.attrs.get("port", "")) or None
    rec_baud = int(rec.attrs.get("baudrate", 115200))
    return chosen, port or (rec_port if chosen == recorded else None), baudrate or rec_baud


def check_same_device(rec: Recording, info: DeviceInfo, switch_backend: bool) -> None:
    """The device a resume reached against the one the recording was made on (kind, firmware, schema)."""
    want = {"device_kind": str(rec.attrs.get("device_kind", "")),
            "firmware_version": str(rec.attrs.get("firmware_version", "")),
            "protocol_schema_hash": str(rec.attrs.get("protocol_schema_hash", ""))}
    got = {"device_kind": info.device_kind, "firmware_version": info.firmware_version,
           "protocol_schema_hash": f"0x{info.schema_hash:08X}"}
    differ = [f"{k} {want[k]!r} -> {got[k]!r}" for k in want if want[k] and want[k] != got[k]]
    if differ and not switch_backend:
        raise ResumeError(f"{rec.path}: the device differs from the one it was recorded on ({'; '.join(differ)}); "
                          "pass --switch-backend to resume on it anyway")


def run_campaign(
    campaign: Campaign | str | Path | None,
    out: str | Path,
    *,
    backend: str | None = None,
    port: str | None = None,
    baudrate: int | None = None,
    resume: bool = False,
    switch_backend: bool = False,
    control: RunControl | None = None,
    on_progress: Callable[[Progress], None] | None = None,
    effects: Any = None,
    seed: int = 0,
    realtime: bool = False,
    link_faults: FaultSpec | None = None,
    on_session: Callable[[Session], None] | None = None,
) -> RunResult:
    """Runs (or resumes) a campaign; returns how it ended. The file stays valid whatever happens.

    A resume reconnects to the backend (and port, baud rate) the recording was made on; another one only with
    switch_backend. A recording with nothing left to run is not reconnected to at all.
    """
    control = control or RunControl()
    out = Path(out)
    done_indices: set[int] = set()
    rec: Recording | None = None
    if resume:
        rec = read_recording(out, traces=False)
        campaign = parse_campaign(str(rec.attrs["campaign_toml"]), f"{out}:campaign_toml", require_plan=False)
        plan = [PlannedCycle(**p) for p in rec.plan]
        order_seed = int(rec.attrs.get("order_seed", -1))
        done_indices = rec.completed_plan_indices()
        backend, port, baudrate = resume_connection(rec, backend, port, baudrate, switch_backend)
        if all(pc.index in done_indices for pc in plan):
            return RunResult(out, rec.ended, [], dict(rec.link), None)
    else:
        if not isinstance(campaign, Campaign):
            campaign = load_campaign(campaign)  # type: ignore[arg-type]
        plan, order_seed = make_plan(campaign)
    # validation passed: only now does anything move
    session = Session.connect(backend or "sim", campaign, port=port, baudrate=baudrate or 115200, effects=effects,
                              seed=seed, realtime=realtime, control=control, link_faults=link_faults)
    if rec is not None:
        try:
            assert session.info is not None
            check_same_device(rec, session.info, switch_backend)
        except ResumeError:
            session.close()
            raise
    if on_session is not None:
        on_session(session)
    progress = Progress(total=len(plan), done=len(done_indices))
    cycles: list[CycleData] = []
    ended = "complete"
    try:
        if resume:
            writer = RecordingWriter(out)
            writer.continue_run()
            session.writer = writer
            recovered = recover_journal(writer, session.calib, done_indices)
            if recovered is not None:
                writer.add_cycle(recovered, run_events=[{"kind": "journal_recovered", "time": now_iso(),
                                                         "plan_index": recovered.plan_index}])
            writer.finish("running", run_events=[{"kind": "resume", "time": now_iso(),
                                                  "completed": len(done_indices)}])
        else:
            session.open_recording(out, plan, order_seed)
            writer = session.writer  # type: ignore[assignment]
        assert writer is not None

        def on_phase(phase: int) -> None:
            progress.phase = phase
            if on_progress:
                on_progress(progress)

        session.on_phase = on_phase
        for pc in plan:
            if pc.index in done_indices:
                continue
            if control.stop_requested.is_set():
                ended = "aborted" if control.abort_requested.is_set() else "stopped"
                break
            progress.setpoint_kpa, progress.repeat, progress.phase = pc.setpoint_kpa, pc.repeat, 0
            if on_progress:
                on_progress(progress)
            try:
                cycle = session.run_cycle(pc.setpoint_kpa, pc.repeat, plan_index=pc.index)
            except CycleInterrupted as exc:
                cycles.append(exc.cycle)  # type: ignore[attr-defined]
                ended = "aborted" if exc.status == "aborted" else f"interrupted: {exc.reason}"
                break
            cycles.append(cycle)
            progress.done += 1
            progress.last_peak_force_n = cycle.peak_force_n
            if on_progress:
                on_progress(progress)
        else:
            if control.stop_requested.is_set() and progress.done < progress.total:
                ended = "stopped"
        writer.finish(ended, session.rig.link_counters(), [{"kind": "end", "time": now_iso(), "ended": ended}])
    except LinkError as exc:
        ended = f"interrupted: link lost: {exc}"
        if session.writer is not None:
            session.writer.finish(ended, session.rig.link_counters())
        raise
    except BaseException as exc:  # whatever else goes wrong, the file says how the run ended
        ended = f"interrupted: {type(exc).__name__}: {exc}"
        if session.writer is not None:
            with contextlib.suppress(Exception):
                session.writer.finish(ended, session.rig.link_counters(),
                                      [{"kind": "end", "time": now_iso(), "ended": ended}])
        raise
    finally:
        session.close()
    truth = getattr(session.rig.sim, "truth", None)
    return RunResult(out, ended, cycles, session.rig.link_counters(), truth)


def remaining(out: str | Path) -> int:
    rec = read_recording(out, traces=False)
    return len(rec.plan) - len(rec.completed_plan_indices())


__all__ = ["Progress", "RunResult", "remaining", "run_campaign"]
