"""The `jamrig` command line: run, resume, status, ports, export, analyze, reconcile, demo, firmware."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from jamrig import __version__
from jamrig.backends import BACKENDS

if TYPE_CHECKING:
    import pandas as pd

    from jamrig.campaign import Campaign, PlannedCycle
    from jamrig.dem.effects import DemEffect

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _cmd_run(a: argparse.Namespace) -> int:
    from jamrig.campaign import CampaignError, PlannedCycle, load_campaign, make_plan, parse_campaign
    from jamrig.campaign.control import RunControl, sigint_control
    from jamrig.campaign.runner import ResumeError, remaining, run_campaign
    from jamrig.progress import TerminalProgress
    from jamrig.recording import read_recording

    if a.resume:
        out = Path(a.resume)
        rec = read_recording(out, traces=False)
        total = len(rec.plan)
        campaign = None
        if remaining(out) == 0:
            print(f"jamrig run: {out} is complete ({total} cycles, ended {rec.ended!r}): nothing to resume; "
                  "the rig was not contacted")
            return 0
    else:
        if not a.campaign or not a.out:
            print("jamrig run: give CAMPAIGN.toml and --out FILE.h5 (or --resume FILE.h5)", file=sys.stderr)
            return 2
        try:
            campaign = load_campaign(a.campaign)
        except CampaignError as exc:
            print(f"jamrig run: invalid campaign, nothing was moved.\n{exc}", file=sys.stderr)
            return 2
        out = Path(a.out)
        if out.exists():
            print(f"jamrig run: {out} exists; use --resume {out} to continue it, or another --out", file=sys.stderr)
            return 2
        total = campaign.n_cycles
        _print_expected(campaign, make_plan(campaign)[0], a.backend or "sim")
    if a.resume:
        done = rec.completed_plan_indices()
        _print_expected(parse_campaign(str(rec.attrs["campaign_toml"]), require_plan=False),
                        [PlannedCycle(**p) for p in rec.plan if p["index"] not in done],
                        a.backend or str(rec.attrs.get("backend", "")))
    control = RunControl()
    bar = TerminalProgress(total, enabled=None if not a.quiet else False)

    def notify(what: str) -> None:
        msg = ("Ctrl-C: finishing this cycle, then stopping (press again to abort now)" if what == "stop"
               else "Ctrl-C again: aborting now, rig to the safe state")
        print(f"\n{msg}", file=sys.stderr, flush=True)

    with sigint_control(control, notify):
        try:
            result = run_campaign(campaign, out, backend=a.backend, port=a.port, baudrate=a.baud,
                                  resume=bool(a.resume), switch_backend=a.switch_backend, control=control,
                                  on_progress=bar, seed=a.seed)
        except ResumeError as exc:
            print(f"jamrig run: {exc}", file=sys.stderr)
            return 2
        finally:
            bar.close()
    _print_summary(result)
    return 0 if result.ended in ("complete", "stopped") else 1


def _print_expected(campaign: Campaign, plan: list[PlannedCycle], backend: str) -> None:
    """The rig time the (remaining) plan needs, before anything moves."""
    from jamrig.campaign.duration import campaign_s, cycle_s, format_s

    total_s = campaign_s(campaign, plan)
    per = [cycle_s(campaign, sp) for sp in sorted({pc.setpoint_kpa for pc in plan})]
    pace = {"sim": "; the simulated rig runs faster than real time",
            "hil": "; the firmware in simavr runs at about real time when the machine is idle, slower under load",
            "replay": "; a replay takes no rig time"}.get(backend, "")
    if plan:
        print(f"plan: {len(plan)} cycles, about {format_s(total_s)} of rig time "
              f"({format_s(min(per))} to {format_s(max(per))} a cycle){pace}")


def _print_summary(result: object) -> None:
    from jamrig.recording import read_recording

    rec = read_recording(result.path, traces=False)  # type: ignore[attr-defined]
    done = rec.complete()
    print(f"recording: {rec.path}")
    print(f"ended: {rec.ended}; {len(done)} of {len(rec.plan)} planned cycles complete")
    link = rec.link
    print("link: " + ", ".join(f"{k} {int(link.get(k, 0))}" for k in
                               ("frames_ok", "crc_errors", "retransmits", "samples_lost", "events_lost")))
    for c in done:
        if c.quality.startswith(("flagged", "excluded")):
            print(f"cycle {c.setpoint_kpa:g} kPa repeat {c.repeat}: {c.quality}")
    by_sp: dict[float, list[float]] = {}
    for c in done:
        if not c.quality.startswith("excluded"):
            by_sp.setdefault(c.setpoint_kpa, []).append(c.peak_force_n)
    if by_sp:
        import numpy as np

        print(f"{'vacuum kPa':>10} {'n':>3} {'median N':>9} {'std N':>7}")
        for sp in sorted(by_sp):
            v = np.asarray(by_sp[sp])
            print(f"{sp:10.1f} {len(v):3d} {np.median(v):9.3f} {np.std(v, ddof=1) if len(v) > 1 else 0.0:7.3f}")
    if rec.ended.startswith(("interrupted", "aborted", "stopped")):
        print(f"resume with: jamrig run --resume {rec.path}")


def _cmd_ports(a: argparse.Namespace) -> int:
    from jamrig.boards import list_serial_ports

    ports = list_serial_ports()
    boards = [p for p in ports if p.board]
    shown = ports if a.all else boards
    for p in shown:
        extra = f"  serial {p.serial_number}" if p.serial_number else ""
        print(f"{p.device:<16} {p.board or '(not a USB board)':<34} USB {p.usb_id}{extra}")
    if not boards:
        print("no Arduino found on USB: plug the board in (a data cable, not a charge-only one)"
              + ("" if a.all else f"; {len(ports)} other serial port(s): jamrig ports --all"))
    elif len(boards) == 1:
        print(f"one board: {boards[0].device} is used when --port is not given")
    return 0


def _cmd_status(a: argparse.Namespace) -> int:
    from jamrig.campaign.session import Session
    from jamrig.protocol import messages as m

    with Session.connect(a.backend, None, port=a.port, baudrate=a.baud) as s:
        info, st, cfg = s.info, s.rig.status(), s.config
        assert info is not None and cfg is not None
        print(f"device: {info.device_kind}, firmware {info.firmware_version}, protocol {info.protocol_version}, "
              f"schema 0x{info.schema_hash:08X}")
        print(f"limits: max vacuum {info.max_vacuum_kpa:g} kPa, travel {info.travel_mm:g} mm, "
              f"max sample rate {info.max_sample_rate_hz} Hz, {info.samples_per_frame} samples/frame")
        flags = [f.name.lower() for f in m.Flag if st.flags & f]
        print(f"state: {m.State(st.state).name.lower()}, phase {st.phase}, fault "
              f"{m.FaultCode(st.fault).name.lower()}, flags {','.join(flags) or '-'}")
        print(f"position {st.position_steps / cfg.steps_per_mm:.3f} mm, vacuum {st.vacuum_pa / 1000:.2f} kPa, "
              f"load {st.load_counts} counts; uptime {st.uptime_ms / 1000:.1f} s, "
              f"commands {st.commands_executed}, dropped samples {st.samples_dropped}, bad frames {st.frames_bad}")
    return 0


def _cmd_export(a: argparse.Namespace) -> int:
    """The cycles analysis uses (the same verdicts: an excluded cycle is left out and named), or --all."""
    from jamrig.recording import read_recording
    from jamrig_analysis.io import InputError, load_hdf5, write_csv

    if not a.csv and not a.summary:
        print("jamrig export: give --csv OUT.csv and/or --summary OUT.csv", file=sys.stderr)
        return 2
    rec = read_recording(a.recording)
    kept = {(float(c.setpoint_kpa), int(c.repeat)) for c in rec.complete()}
    if not a.all:
        try:
            data = load_hdf5(a.recording)
        except InputError as exc:
            print(f"jamrig export: {exc}; --all exports them anyway", file=sys.stderr)
            return 1
        kept = {(float(s), int(r)) for s, r in zip(data.cycles["setpoint_kpa"], data.cycles["repeat"], strict=True)}
        for note in data.quality_notes("recording"):
            print(f"{note} (--all exports it)", file=sys.stderr)

    def only_kept(df: pd.DataFrame) -> pd.DataFrame:
        return df[[(float(s), int(r)) in kept for s, r in zip(df["setpoint_kpa"], df["repeat"], strict=True)]]

    if a.csv:
        Path(a.csv).parent.mkdir(parents=True, exist_ok=True)
        write_csv(only_kept(rec.trace_frame()), a.csv)
        print(f"wrote {a.csv}")
    if a.summary:
        Path(a.summary).parent.mkdir(parents=True, exist_ok=True)
        write_csv(only_kept(rec.summary_frame()), a.summary)
        print(f"wrote {a.summary}")
    return 0


def _cmd_analyze(a: argparse.Namespace) -> int:
    from jamrig.progress import StepProgress
    from jamrig_analysis.summary import ANALYZE_STEPS, analyze

    bar = StepProgress("analyze", len(ANALYZE_STEPS))
    try:
        result = analyze(Path(a.recording), Path(a.out), on_step=bar)
    finally:
        bar.close()
    for note in result.data.quality_notes("recording"):
        print(note)
    print(result.setpoints.to_string(index=False))
    if result.fit is not None:
        print(f"linear fit: {result.fit.equation()}")
    if result.weighted_fit is not None:
        print(f"weighted by repeat scatter: {result.weighted_fit.equation()}")
    for p in result.paths.values():
        print(f"wrote {p}")
    return 0


def _cmd_compare(a: argparse.Namespace) -> int:
    from jamrig_analysis.compare import compare

    out = compare([Path(p) for p in a.inputs], Path(a.out), labels=a.label)
    print(out.table.to_string(index=False))
    for p in out.paths.values():
        print(f"wrote {p}")
    return 0


def _cmd_reconcile(a: argparse.Namespace) -> int:
    from jamrig.progress import StepProgress
    from jamrig_analysis.reconcile import RECONCILE_STEPS, reconcile, verdict_lines

    bar = StepProgress("reconcile", len(RECONCILE_STEPS))
    try:
        report = reconcile(Path(a.sim), Path(a.real), Path(a.out), on_step=bar)
    finally:
        bar.close()
    for line in verdict_lines(report):
        print(line)
    if a.resimulate:
        from jamrig.dem.resimulate import lines, resimulate
        from jamrig.dem.run import LiggghtsError

        try:
            doc = resimulate(Path(a.sim), Path(a.real), Path(a.out), report.doc)
        except LiggghtsError as exc:
            print(f"jamrig reconcile --resimulate: LIGGGHTS failed: {exc}", file=sys.stderr)
            return 1
        for line in lines(doc):
            print(line)
    return 0


def _cmd_reconcile_bench(a: argparse.Namespace) -> int:
    from jamrig.bench.reconcile_accuracy import reconcile_bench

    doc = reconcile_bench(a.trials, a.seed, Path(a.out), workers=a.workers, generator=a.generator)
    s = doc["summary"]

    def pct(v: float | None) -> str:
        return "-" if v is None else f"{v:.1%}"

    print(f"reconcile-bench ({a.generator}): {s['trials']} blind trials in {s['wall_s']:.0f} s: "
          f"accuracy {pct(s['accuracy'])}, single effects at delta chi2 >= 100 {pct(s['single_clear_accuracy'])}, "
          f"both of two named {pct(s['pair_both_named_rate'])} ({pct(s['pair_distinct_both_named_rate'])} of the "
          f"{s['pair_distinct_trials']} where each adds delta chi2 >= 100 beside the other), "
          f"false positives {pct(s['false_positive_rate'])}, "
          f"wrong names on out-of-vocabulary {pct(s['oov_wrong_name_rate'])}")
    for key, label in (("loso_vs_gp", "leave-one-setpoint-out"), ("extrapolation_vs_gp", "extrapolation > 50 kPa")):
        g = s[key]
        if g.get("trials"):
            print(f"  vs GP discrepancy, {label}: at most the GP's error in {pct(g['share_at_most_gp'])} of "
                  f"{g['trials']} trials, median ratio {g['median_ratio']:.3g}, max {g['max_ratio']:.3g}")
    for name, d in s["per_effect"].items():
        print(f"  {name:22s} {d['correct']:3d} / {d['trials']:3d}")
    for err in s["errors"]:
        print(f"  error: {err}")
    print(f"wrote {Path(a.out) / 'bench.json'} and {Path(a.out) / 'confusion.png'}")
    return 0


def _cmd_demo(a: argparse.Namespace) -> int:
    from jamrig.demo import demo

    return demo(Path(a.out))


def _dem_effects(a: argparse.Namespace) -> list[DemEffect]:
    from jamrig.dem.effects import effects_from_report, parse_effect

    effects = [parse_effect(t) for t in a.effect or []]
    if a.effects_from:
        effects += effects_from_report(a.effects_from)
    return effects


def _cmd_dem(a: argparse.Namespace) -> int:
    from jamrig.dem import run_dem
    from jamrig.dem.run import LiggghtsError
    from jamrig.dem.slurm import SlurmOptions

    if a.write_deck:
        from jamrig.dem.jobs import SCRIPT, write_jobs
        from jamrig.dem.slurm import RATE_PER_RANK, core_hours

        jobs, steps = write_jobs(a.campaign, a.write_deck, scale=a.scale, seeds=a.seeds, np=a.np,
                                 effects=_dem_effects(a))
        n_settle = sum(j.kind == "settle" for j in jobs)
        lo, hi = core_hours(steps)
        print(f"wrote {n_settle} settle and {len(jobs) - n_settle} pressure decks under {a.write_deck} (nothing run); "
              f"run them in order with {Path(a.write_deck) / SCRIPT}\n{steps:.3g} particle steps in all: {lo:.3g}-"
              f"{hi:.3g} core-hours at {RATE_PER_RANK[0]:.0e}-{RATE_PER_RANK[1]:.0e} particle-steps/s per rank")
        return 0
    if not a.out:
        print("jamrig dem: give --out FILE.h5 (or --write-deck DIR to write the decks only)", file=sys.stderr)
        return 2
    try:
        opts = SlurmOptions(partition=a.partition, ranks=a.np, time_limit=a.time_limit, account=a.account)
        out = run_dem(a.campaign, a.out, scale=a.scale, np=a.np, seeds=a.seeds, progress=not a.quiet,
                      workdir=a.jobs_dir, executor=a.executor, slurm_options=opts, effects=_dem_effects(a),
                      reuse_beds=not a.no_bed_cache)
    except LiggghtsError as exc:
        print(f"jamrig dem: LIGGGHTS failed: {exc}", file=sys.stderr)
        return 1
    print(f"recording: {out}")
    return 0


def _cmd_gui(a: argparse.Namespace, rest: list[str]) -> int:
    from jamrig.gui.app import main as gui_main

    return gui_main(rest)


def _cmd_bench(a: argparse.Namespace) -> int:
    from jamrig.bench.run import run_all

    figures = run_all(Path(a.out), a.only)
    return 0 if figures else 1


def _cmd_firmware(a: argparse.Namespace) -> int:
    from jamrig import firmware_flash as ff

    try:
        if a.action == "build":
            hex_path, size = ff.build_firmware(a.baud)
            print(size)
            print(f"firmware: {hex_path} for {a.baud} baud ({ff.hex_data_bytes(hex_path)} B of program)")
            return 0
        r = ff.flash_board(a.port, a.baud, Path(a.hex) if a.hex else None, bootloader_baud=a.bootloader_baud)
    except ff.FlashError as exc:
        print(f"jamrig firmware {a.action}: {exc}", file=sys.stderr)
        return 1
    from jamrig.protocol import messages as m

    print(f"firmware: {r.port} runs jamrig firmware {r.firmware_version} ({r.device_kind}), schema "
          f"0x{r.schema_hash:08X} (this host: 0x{m.SCHEMA_HASH:08X}) at {r.baudrate} baud")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jamrig", description="Control, acquisition and analysis for granular "
                                "(jamming) gripper test rigs.")
    p.add_argument("--version", action="version", version=f"jamrig {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def backend_args(sp: argparse.ArgumentParser, resumable: bool = False) -> None:
        sp.add_argument("--backend", choices=list(BACKENDS), default=None if resumable else "sim",
                        help="sim: simulated rig over a pty; serial: a real device on --port; "
                             "hil: the real firmware in simavr against the simulated rig's physics; "
                             "replay: the complete cycles of the recording named by --port played back"
                             + (" (default sim; on --resume the recording's own)" if resumable else " (default sim)"))
        sp.add_argument("--port", help="serial port (e.g. /dev/ttyACM0) or pyserial URL; for replay the FILE.h5"
                        + (" (on --resume the recording's own)" if resumable else ""))
        sp.add_argument("--baud", type=int, default=None if resumable else 115200,
                        help="baud rate (default 115200" + ("; on --resume the recording's)" if resumable else ")"))

    r = sub.add_parser("run", help="run a campaign into a recording (or --resume one)")
    r.add_argument("campaign", nargs="?", help="campaign TOML file")
    r.add_argument("--out", help="recording to write (FILE.h5)")
    r.add_argument("--resume", metavar="FILE.h5", help="continue an interrupted recording at its first "
                   "incomplete cycle")
    r.add_argument("--seed", type=int, default=0, help="simulated rig's random seed")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--switch-backend", action="store_true",
                   help="with --resume: continue on another backend or device than the recording's (each cycle "
                   "records the device it ran on)")
    backend_args(r, resumable=True)
    r.set_defaults(func=_cmd_run)

    s = sub.add_parser("status", help="talk to a device and print its info and state")
    backend_args(s)
    s.set_defaults(func=_cmd_status)

    po = sub.add_parser("ports", help="list the connected boards (Arduino, CH340 and FTDI by USB id)")
    po.add_argument("--all", action="store_true", help="list every serial port, boards or not")
    po.set_defaults(func=_cmd_ports)

    co = sub.add_parser("compare", help="several campaigns (polished vs matte, DEM vs rig) on one holding-force axis")
    co.add_argument("inputs", nargs="+", help="recordings (.h5), trace CSVs or summary CSVs, two or more")
    co.add_argument("--out", required=True, help="folder for compare.png and compare.csv")
    co.add_argument("--label", action="append", help="a legend label per input, in order (default: grain and "
                    "campaign name, else the file name)")
    co.set_defaults(func=_cmd_compare)

    e = sub.add_parser("export", help="export a recording as CSV")
    e.add_argument("recording", help="the recording to export (FILE.h5)")
    e.add_argument("--csv", help="long trace CSV: setpoint_kpa,repeat,t_s,position_mm,pressure_kpa,force_n,phase")
    e.add_argument("--summary", help="summary CSV: setpoint_kpa,repeat,peak_force_n")
    e.add_argument("--all", action="store_true",
                   help="every complete cycle, also those analysis excludes (lost samples, gaps in the lift)")
    e.set_defaults(func=_cmd_export)

    an = sub.add_parser("analyze", help="peak forces, per-setpoint statistics, fit and figures")
    an.add_argument("recording", help="a recording (.h5), a long trace CSV or a summary CSV")
    an.add_argument("--out", required=True, help="output folder")
    an.set_defaults(func=_cmd_analyze)

    rc = sub.add_parser("reconcile", help="locate and explain where a simulation and a recording disagree")
    rc.add_argument("--sim", required=True, help="simulation: recording .h5, trace CSV or summary CSV")
    rc.add_argument("--real", required=True, help="measurement: recording .h5, trace CSV or summary CSV")
    rc.add_argument("--out", required=True, help="output folder for report.json, report.md and figures")
    rc.add_argument("--resimulate", action="store_true",
                    help="--sim a `jamrig dem` recording: run that DEM again with the named effects and their "
                         "fitted parameters inside, reconcile it against the same recording, and compare plain "
                         "DEM, DEM + analytic correction and DEM with the physics (OUT/resimulate.json)")
    rc.set_defaults(func=_cmd_reconcile)

    rb = sub.add_parser("reconcile-bench", help="score reconcile on blind cases with hidden effects")
    rb.add_argument("--trials", type=int, default=200, help="number of blind cases")
    rb.add_argument("--seed", type=int, default=1, help="seed of the case generator")
    rb.add_argument("--generator", choices=("independent", "sim"), default="independent",
                    help="independent: written from the physical descriptions (several forms per effect, two "
                    "effects, out-of-vocabulary); sim: the simulated rig's own formulas")
    rb.add_argument("--workers", type=int, default=2, help="worker processes")
    rb.add_argument("--out", required=True, help="output folder for bench.json and confusion.png")
    rb.set_defaults(func=_cmd_reconcile_bench)

    d = sub.add_parser("demo", help="smoke campaign on the simulated rig, analysed, with its report")
    d.add_argument("--out", default="build/demo", help="folder for the recording, CSVs and report (default build/demo)")
    d.set_defaults(func=_cmd_demo)

    dm = sub.add_parser("dem", help="run the campaign's DEM model on LIGGGHTS into a recording")
    dm.add_argument("campaign", help="campaign TOML file")
    dm.add_argument("--out", help="recording to write (FILE.h5, backend dem)")
    dm.add_argument("--write-deck", metavar="DIR", help="write every job's LIGGGHTS deck and meshes into DIR with "
                    "run_all.sh, and run nothing")
    dm.add_argument("--scale", choices=["ci", "paper"], default="ci",
                    help="ci: a reduced bed (minutes; the run prints its estimate from the measured speed); "
                         "paper: the paper's full bed (hours on one machine)")
    dm.add_argument("--np", type=int, default=1, help="MPI ranks (mpirun -np N)")
    dm.add_argument("--seeds", type=int, default=None, help="insertion seeds per setpoint (default 3 ci, 5 paper)")
    dm.add_argument("--quiet", action="store_true", help="no progress output")
    dm.add_argument("--executor", choices=["local", "slurm"], default="local",
                    help="local: every job here, one after another (default); slurm: the jobs as sbatch job arrays "
                         "(settle, then pressure after it), resumable: finished jobs are not run again")
    dm.add_argument("--jobs-dir", metavar="DIR", default=None,
                    help="keep the jobs' decks and LIGGGHTS outputs in DIR (default: a temporary folder for local, "
                         "OUT.jobs for slurm, which must be on a file system the compute nodes share)")
    dm.add_argument("--no-bed-cache", action="store_true",
                    help="settle every seed's bed afresh (default: reuse a bed settled before with the same deck, "
                         "kept in $JAMRIG_DEM_BED_CACHE or ~/.cache/jamrig/dem-beds)")
    dm.add_argument("--effect", action="append", metavar="NAME:param=value,...",
                    help="put a reconcile effect into the DEM's pressure runs (repeatable): "
                         "pressure_offset:offset_kpa=V, jamming_threshold:threshold_kpa=V, "
                         "pressure_leak:leak_rate_per_s=V, membrane_stretch:onset_kpa=V,loss_at_top=V (or decay_kpa), "
                         "seal_suction:sealed_area_mm2=V[,onset_kpa=V], frame_compliance:frame_stiffness_n_per_mm=V, "
                         "packing_history")
    dm.add_argument("--effects-from", metavar="REPORT.json",
                    help="put the effects a reconcile report named, with their fitted parameters, into the DEM")
    dm.add_argument("--partition", default=None, help="slurm: partition to submit to (default: the cluster's)")
    dm.add_argument("--time-limit", default="01:00:00",
                    help="slurm: time limit of one job (Slurm's forms: MM, HH:MM:SS, D-HH:MM:SS; default 01:00:00)")
    dm.add_argument("--account", default=None, help="slurm: account to charge the jobs to")
    dm.set_defaults(func=_cmd_dem)

    g = sub.add_parser("gui", help="live view: operate the rig and watch the campaign (Qt window)",
                       add_help=False)
    g.set_defaults(func=_cmd_gui, passthrough=True)

    b = sub.add_parser("bench", help="run the benchmarks into OUT/bench.json and OUT/bench.md")
    b.add_argument("--out", default="build", help="folder for bench.json and bench.md (default build)")
    b.add_argument("--only", nargs="*", help="benchmark groups to run (default: all)")
    b.set_defaults(func=_cmd_bench)

    fw = sub.add_parser("firmware", help="build the Uno firmware, or build, flash and verify it in one step")
    fw.add_argument("action", choices=["build", "flash"], help="build: the hex and its size; flash: build, find the "
                    "board, write it with avrdude, check the handshake")
    fw.add_argument("--port", help="serial port of the Uno (default: the only board connected, see `jamrig ports`)")
    fw.add_argument("--baud", type=int, default=115200, choices=[115200, 1000000],
                    help="the line rate the firmware is built for and checked at (default 115200)")
    fw.add_argument("--hex", default=None, help="flash this hex instead of building one")
    fw.add_argument("--bootloader-baud", type=int, default=115200,
                    help="the bootloader's rate: 115200 for an Uno's Optiboot, 57600 for old clones")
    fw.set_defaults(func=_cmd_firmware)
    return p


def _suggest_command(parser: argparse.ArgumentParser, argv: list[str]) -> str | None:
    """`did you mean` for a mistyped command (jamrig analyse → analyze)."""
    import difflib

    if not argv or argv[0].startswith("-"):
        return None
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    if argv[0] in sub.choices:
        return None
    close = difflib.get_close_matches(argv[0], list(sub.choices), n=1, cutoff=0.6)
    hint = f"; did you mean `jamrig {close[0]}`?" if close else f"; the commands are {', '.join(sub.choices)}"
    return f"jamrig: unknown command {argv[0]!r}{hint}"


def _known_errors() -> tuple[type[BaseException], ...]:
    """What a command reports as one line (imported only once a command failed: `--help` stays light)."""
    from jamrig.backends import BackendError
    from jamrig.campaign import CampaignError
    from jamrig.link import LinkError
    from jamrig.recording import RecordingError

    return (BackendError, CampaignError, RecordingError, LinkError, FileExistsError, ValueError, OSError)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    typo = _suggest_command(parser, sys.argv[1:] if argv is None else argv)
    if typo:
        print(typo, file=sys.stderr)
        return 2
    args, rest = parser.parse_known_args(argv)
    try:
        if getattr(args, "passthrough", False):
            return int(args.func(args, rest))
        if rest:
            build_parser().parse_args(argv)  # reports the unknown arguments and exits 2
        return int(args.func(args))
    except KeyboardInterrupt:
        print(f"jamrig {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if not isinstance(exc, _known_errors()):
            raise
        print(f"jamrig {args.command}: {exc}", file=sys.stderr)
        return 1
