"""`jamrig demo`: the smoke campaign on the simulated rig, exported, analysed and reported."""

from __future__ import annotations

import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING

from jamrig.campaign import load_campaign
from jamrig.campaign.runner import run_campaign
from jamrig.recording import Recording, read_recording
from jamrig_analysis.io import write_csv

if TYPE_CHECKING:
    from jamrig_analysis.summary import AnalysisResult

SMOKE = Path(__file__).resolve().parents[2] / "examples" / "smoke.toml"


def demo(out_dir: Path, campaign_path: Path = SMOKE) -> int:
    """Runs the whole chain; prints what it did and where the results are."""
    from jamrig_analysis.summary import analyze

    out_dir.mkdir(parents=True, exist_ok=True)
    rec_path = out_dir / "smoke.h5"
    for stale in (rec_path, rec_path.with_name(rec_path.name + ".journal")):
        stale.unlink(missing_ok=True)
    campaign = load_campaign(campaign_path)
    print(f"demo: running campaign {campaign.name!r} ({campaign.n_cycles} cycles: "
          f"{', '.join(f'{s:g}' for s in campaign.pressures.setpoints_kpa)} kPa x {campaign.pressures.repeats}) "
          "on the simulated rig over a pty, speaking the real protocol")
    t0 = time.monotonic()
    result = run_campaign(campaign, rec_path, backend="sim")
    wall_s = time.monotonic() - t0
    rec = read_recording(rec_path)
    virtual_s = sum(float(c.traces["t_s"][-1]) for c in rec.complete() if c.n_samples)
    print(f"demo: recorded {len(rec.complete())} cycles, {sum(c.n_samples for c in rec.cycles)} samples in "
          f"{wall_s:.1f} s ({virtual_s:.0f} s of rig time, {virtual_s / wall_s:.0f}x real time); ended: {result.ended}")
    trace_csv, summary_csv = out_dir / "smoke-traces.csv", out_dir / "smoke-summary.csv"
    write_csv(rec.trace_frame(), trace_csv)
    write_csv(rec.summary_frame(), summary_csv)
    analysis = analyze(rec_path, out_dir / "analysis")
    report = out_dir / "report.md"
    write_report(report, rec, analysis, wall_s, virtual_s)
    print("demo: wrote")
    for p in (rec_path, trace_csv, summary_csv, *analysis.paths.values(), report):
        print(f"  {p}")
    return 0 if result.ended == "complete" else 1


def write_report(path: Path, rec: Recording, analysis: AnalysisResult, wall_s: float, virtual_s: float) -> None:
    """A one-page Markdown report of the demo run: provenance, table, fit and figures."""
    at = rec.attrs
    link = ", ".join(f"{k} {int(v)}" for k, v in rec.link.items()
                     if k in ("frames_ok", "crc_errors", "retransmits", "samples_lost"))
    lines = [
        f"# jamrig demo: {at['campaign_name']}",
        "",
        f"- recording: `{rec.path.name}` ({at['backend']} backend, device {at['device_kind']}, "
        f"firmware {at['firmware_version']}, protocol schema {at['protocol_schema_hash']})",
        f"- ended: {rec.ended}; {len(rec.complete())} of {len(rec.plan)} cycles complete",
        f"- run time {wall_s:.1f} s wall for {virtual_s:.0f} s of rig time",
        f"- link: {link}",
        "",
        "## Holding force per setpoint",
        "",
        "```",
        analysis.setpoints.to_string(index=False),
        "```",
        "",
    ]
    if analysis.fit is not None:
        lines += [f"Linear fit: {analysis.fit.equation()}", ""]
    for key in ("holding_force", "trace"):
        p = analysis.paths.get(key)
        if p is not None:
            lines += [f"![{key}]({Path(p).relative_to(path.parent)})", ""]
    path.write_text("\n".join(lines))
    shutil.copy(SMOKE, path.parent / "campaign.toml")
