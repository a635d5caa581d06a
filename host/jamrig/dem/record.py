"""Turns DEM histories into jamrig cycles and writes them as a normal recording (backend `dem`) with provenance.

Mapping to the rig's columns (see DEM.md):
- `t_s`: time step x dt since the insertion started (the settle run and the cycle's pressure run are
  one continuous simulation: the pressure run restarts from the settle run's last step);
- `position_mm` = `rig.contact_depth_mm` + 1000 x (cube top height above the container bottom): the
  rig's "travel down from home", with the bag touching the cube at contact_depth_mm. It rises while
  the cube enters the bed (phase 4) and falls while it leaves (phase 6), as on the rig;
- `force_n` = the z force of the beads on the cube: positive when the bed pulls the cube into it,
  i.e. "the gripper pulls the object up";
- `pressure_kpa`: the membrane pressure the wall forces apply (0 before phase 5, ramped, then the setpoint);
- `phase`: insertion 1, settling 2, cube into the bed (and rest) 4, pressure + settle 5, cube out 6;
- `sample_counter` counts the printed samples; the raw device columns (`load_counts`,
  `position_steps`, `vacuum_pa`, `flags`) are zero: there is no device.
"""

from __future__ import annotations

import datetime as dt
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import h5py
import numpy as np

from jamrig import __version__
from jamrig.campaign.config import Campaign
from jamrig.dem.deck import PHASE_CUBE_OUT, DemModel
from jamrig.dem.parse import History
from jamrig.recording.model import CycleData, RunMeta
from jamrig.recording.writer import RecordingWriter
from jamrig_analysis.peaks import extract_peak

BACKEND = "dem"
DEVICE_KIND = "simulated"


def now_iso() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class CycleRun:
    """The outputs behind one recorded cycle: its seed's settle run and its own pressure run."""

    plan_index: int
    setpoint_kpa: float
    seed_index: int  # 0-based; the cycle's repeat is seed_index + 1
    insertion_seed: int
    settle: History
    pressure: History
    deck: str
    log_text: str
    history_text: str
    started: str
    wall_s: float
    step_offset: int = 0  # steps of earlier cycles on the same bed before this one's pressure run


def cycle_traces(model: DemModel, contact_depth_mm: float, settle: History, pressure: History,
                 step_offset: int = 0) -> dict[str, np.ndarray]:
    """The recording's trace columns from the two histories (settle rows before the pressure run's first step). A
    cycle on a reused bed is laid on a fresh cycle's timeline (its steps less `step_offset`)."""
    p_step = pressure["step"] - step_offset
    first = int(p_step[0]) if len(pressure) else np.iinfo(np.int64).max
    keep = settle["step"] < first
    step = np.concatenate([settle["step"][keep], p_step])
    phase = np.concatenate([settle["phase"][keep], pressure["phase"]]).astype(np.uint8)
    force = np.concatenate([settle["cube_fz_n"][keep], pressure["cube_fz_n"]])
    p_kpa = np.concatenate([settle["pressure_pa"][keep], pressure["pressure_pa"]]) / 1000.0
    top_m = np.array([model.cube_top_z_m(int(s)) for s in step])
    n = len(step)
    zeros = np.zeros(n)
    return {
        "t_s": step * model.timestep_s,
        "position_mm": contact_depth_mm + 1000.0 * top_m,
        "pressure_kpa": p_kpa,
        "force_n": force,
        "phase": phase,
        "load_counts": zeros.astype(np.int32),
        "position_steps": zeros.astype(np.int32),
        "vacuum_pa": zeros.astype(np.int32),
        "sample_counter": np.arange(n, dtype=np.uint32),
        "flags": zeros.astype(np.uint8),
    }


def _phase_events(traces: dict[str, np.ndarray]) -> list[dict]:
    ph, t = traces["phase"], traces["t_s"]
    starts = np.flatnonzero(np.r_[True, ph[1:] != ph[:-1]])
    return [{"t_s": float(t[i]), "kind": "PHASE_EVENT", "phase": int(ph[i])} for i in starts]


def make_cycle(model: DemModel, campaign: Campaign, run: CycleRun) -> CycleData:
    """A complete CycleData with traces, events and the peak force (jamrig_analysis.peaks.extract_peak)."""
    tr = cycle_traces(model, campaign.rig.contact_depth_mm, run.settle, run.pressure, run.step_offset)
    if not np.any(tr["phase"] == PHASE_CUBE_OUT):
        raise ValueError(f"cycle {run.plan_index}: the pressure run printed no phase-6 samples")
    pk = extract_peak(tr["t_s"], tr["position_mm"], tr["force_n"], tr["phase"])
    events = _phase_events(tr)
    events.append({"t_s": float(tr["t_s"][-1]), "kind": "CYCLE_RESULT", "peak_force_n": pk.peak_force_n,
                   "peak_position_mm": pk.peak_position_mm, "insertion_seed": run.insertion_seed,
                   "wall_s": round(run.wall_s, 3)})
    return CycleData(
        plan_index=run.plan_index, setpoint_kpa=run.setpoint_kpa, repeat=run.seed_index + 1, status="complete",
        started=run.started, peak_force_n=pk.peak_force_n, peak_position_mm=pk.peak_position_mm,
        release_displacement_mm=pk.release_displacement_mm, firmware_peak_force_n=float(np.max(
            tr["force_n"][tr["phase"] == PHASE_CUBE_OUT])), traces=tr, events=events,
    )


def model_json(model: DemModel) -> str:
    """The model's numbers as JSON (stored as the recording's `calibration` and under /dem)."""
    d = asdict(model)
    d["timestep_check"]["rayleigh_fraction"] = model.timestep_check.rayleigh_fraction
    d["timestep_check"]["hertz_fraction"] = model.timestep_check.hertz_fraction
    d["particle_steps"] = model.particle_steps
    d["cube_in_speed_m_s"] = model.cube_in_speed_m_s
    d["cube_out_speed_m_s"] = model.cube_out_speed_m_s
    return json.dumps(d, sort_keys=True)


class DemRecordingWriter(RecordingWriter):
    """RecordingWriter plus the DEM provenance (decks, logs, histories) as string datasets, written atomically."""

    def add_text(self, group: str, texts: dict[str, str], attrs: dict[str, object] | None = None) -> None:
        with self._update() as f:
            g = f.require_group(group)
            for name, text in texts.items():
                if name in g:
                    del g[name]
                g.create_dataset(name, data=text, dtype=h5py.string_dtype())
            for k, v in (attrs or {}).items():
                g.attrs[k] = v


def run_meta(campaign: Campaign, model: DemModel, plan: list[dict], liggghts_version: str) -> RunMeta:
    version = liggghts_version.split()[-1] if liggghts_version else "unknown"
    return RunMeta(
        created=now_iso(), host_version=__version__, firmware_version=version, protocol_schema_hash="none",
        device_kind=DEVICE_KIND, backend=BACKEND, campaign_toml=campaign.source_text, campaign_name=campaign.name,
        order_seed=-1, calibration=model_json(model), plan=json.dumps(plan),
    )


def write_cycle(writer: DemRecordingWriter, model: DemModel, campaign: Campaign, run: CycleRun) -> CycleData:
    """Adds the cycle and, in its group, the pressure deck, log and history it came from."""
    cycle = make_cycle(model, campaign, run)
    name = writer.add_cycle(cycle)
    writer.add_text(f"cycles/{name}", {"dem_deck": run.deck, "dem_log": run.log_text,
                                       "dem_history": run.history_text},
                    {"dem_seed_index": run.seed_index, "dem_insertion_seed": run.insertion_seed})
    return cycle


def write_settle_provenance(writer: DemRecordingWriter, seed_index: int, insertion_seed: int, deck: str,
                            log_text: str, history_text: str, wall_s: float, reused_bed: str = "") -> None:
    """The settle run's deck, log and history; `reused_bed` is the bed cache's key when the bed came from there
    (wall_s is then the original settle's)."""
    writer.add_text(f"dem/settle/{seed_index + 1:02d}", {"deck": deck, "log": log_text, "history": history_text},
                    {"insertion_seed": insertion_seed, "wall_s": wall_s, "reused_bed": reused_bed})


def open_recording(path: Path, campaign: Campaign, model: DemModel, plan: list[dict],
                   liggghts_version: str, meshes: dict[str, str]) -> DemRecordingWriter:
    writer = DemRecordingWriter(path)
    writer.create(run_meta(campaign, model, plan, liggghts_version))
    writer.add_text("dem", {"model": model_json(model), "notes": "\n".join(model.notes), **meshes},
                    {"scale": model.scale, "liggghts_version": liggghts_version})
    return writer
