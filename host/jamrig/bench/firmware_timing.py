"""Firmware timing for `make bench`, cycle-exact in simavr (hil/timing.c): step ISR, jitter, latency, loop period."""

from __future__ import annotations

import dataclasses
import itertools
import random
import statistics
from dataclasses import dataclass

from jamrig.bench.figure import Figure, at_least, at_most
from jamrig.hil.timing import (
    BASE_CONFIG,
    F_CPU,
    PIN_PUMP,
    PIN_VENT,
    TimingRun,
    as_host_sends,
    at_s,
    device_info,
    firmware_elf,
    frame,
    ring_samples,
    run_timing,
)
from jamrig.protocol import messages as m

STEP_VECTOR = 11  # TIMER1_COMPA
JITTER_LIMIT = 0.02
STEPS_PER_MM = BASE_CONFIG.steps_per_mm
BAUD = 115200


def note(rate_hz: int) -> str:
    return (f"firmware.elf ({BAUD} baud) in simavr at 16 MHz, one instruction per avr_run; {rate_hz} Hz telemetry "
            "(the INFO maximum) streaming")


@dataclass(frozen=True)
class Move:
    start_s: float
    end_s: float
    rate_hz: float  # requested steps/s
    target_um: int


def script(rate_hz: int, seed: int = 9) -> tuple[list[tuple[int, bytes]], list[Move], list[tuple[int, str]]]:
    """SET_CONFIG (telemetry at rate_hz), HOME, moves at 2.5, 5, 10, 20, 20 and 25 (clamped) kHz; from the
    first move on, SET_VACUUM / VENT pairs at pseudo-random phases (their latencies are measured)."""
    seq = 0

    def nxt() -> int:
        nonlocal seq
        seq += 1
        return seq

    config = dataclasses.replace(BASE_CONFIG, sample_rate_hz=rate_hz)
    frames: list[tuple[int, bytes]] = [(at_s(0.05), frame(m.SetConfig(config=config), nxt())),
                                       (at_s(0.10), frame(m.Home(), nxt()))]
    moves: list[Move] = []
    t = 1.35  # homing: 2000 steps at 5 mm/s
    pos = 0
    for rate, target in ((2_500, 5_000), (5_000, 15_000), (10_000, 35_000), (20_000, 0), (20_000, 40_000),
                         (25_000, 0)):
        speed = int(rate * 1000 / STEPS_PER_MM)
        dur = abs(target - pos) / min(speed, 20_000 * 1000 / STEPS_PER_MM) + 0.12
        moves.append(Move(t, t + dur, rate, target))
        frames.append((at_s(t), frame(m.Move(target_um=target, speed_um_s=speed), nxt())))
        pos = target
        t += dur + 0.05
    rng = random.Random(seed)
    cmds: list[tuple[int, str]] = []  # (index into the sorted script, kind)
    c = moves[0].start_s + 0.03
    kind = "set_vacuum"
    while c < t - 0.05:
        if all(abs(c - mv.start_s) > 0.02 for mv in moves):
            msg: m.Message = m.SetVacuum(target_pa=30000) if kind == "set_vacuum" else m.Vent()
            frames.append((at_s(c), frame(msg, nxt())))
            cmds.append((at_s(c), kind))
            kind = "vent" if kind == "set_vacuum" else "set_vacuum"
        c += 0.011 + rng.random() * 0.013
    return as_host_sends(frames, t), moves, cmds


def step_jitter(run: TimingRun, mv: Move) -> tuple[float, float, float, int]:
    """(measured step rate in the cruise, jitter = largest |period - median| / median, its 99th
    percentile, periods) over the
    middle 80 % of the move's steps (its ramps excluded)."""
    edges = [c for c in run.steps if at_s(mv.start_s) <= c <= at_s(mv.end_s + 0.04)]
    n = len(edges)
    mid = edges[n // 10: n - n // 10]
    periods = [b - a for a, b in itertools.pairwise(mid)]
    med = statistics.median(periods)
    dev = sorted(abs(p - med) for p in periods)
    return F_CPU / med, dev[-1] / med, dev[int(0.99 * (len(dev) - 1))] / med, len(periods)


def latencies(run: TimingRun, frames: list[tuple[int, bytes]], cmds: list[tuple[int, str]]) -> dict[str, list[int]]:
    """Cycles from each command frame's last byte arriving to its action on the pins: SET_VACUUM the
    pump switching on, VENT the vent valve opening."""
    order = [c for c, _ in sorted(frames, key=lambda x: x[0])]
    if len(run.delims) != len(order):
        raise AssertionError(f"{len(run.delims)} frame ends arrived for {len(order)} frames sent")
    delim_at = dict(zip(order, run.delims, strict=True))
    out: dict[str, list[int]] = {"set_vacuum": [], "vent": []}
    for sent, kind in cmds:
        d = delim_at[sent]
        pin, level = (PIN_PUMP, 1) if kind == "set_vacuum" else (PIN_VENT, 0)
        edge = next((cyc for p, lv, cyc in run.pins if p == pin and lv == level and cyc >= d), None)
        if edge is None:
            raise AssertionError(f"{kind} at cycle {d}: no pin edge followed")
        out[kind].append(edge - d)
    return out


def figures() -> list[Figure]:
    elf = firmware_elf(BAUD)
    rate = device_info(elf).max_sample_rate_hz
    frames, moves, cmds = script(rate)
    run = run_timing(elf, moves[-1].end_s + 0.1, frames)
    replies = [f.message for _, f in run.frames() if not isinstance(f.message, m.Samples) and f.message.KIND != "event"]
    naks = [r for r in replies if isinstance(r, m.Nak)]
    if naks:
        raise AssertionError(f"the timing script got NAKs: {naks[:4]}")
    step_isr = [d for v, _, d in run.isrs if v == STEP_VECTOR]
    figs = [Figure("step interrupt duration (worst)", max(step_isr), "cycles", "one 20 kHz step period (800 cycles)",
                   F_CPU / 20_000,
                   note=f"TIMER1_COMPA from vector taken to reti, {len(step_isr)} interrupts, median "
                        f"{statistics.median(step_isr):g} cycles = {statistics.median(step_isr) / 16:.1f} us; "
                        + note(rate))]
    best = 0.0
    parts = []
    for mv in moves:
        step_rate, jit, p99, n = step_jitter(run, mv)
        parts.append(f"{mv.rate_hz / 1000:g} kHz asked: {step_rate:.0f}/s, jitter {100 * jit:.2f} % "
                     f"(p99 {100 * p99:.2f} %, {n} periods)")
        if jit <= JITTER_LIMIT:
            best = max(best, step_rate)
    figs.append(Figure("max step rate with period jitter <= 2 %", best, "steps/s", "target 20 kHz", 20_000,
                       ">= 20 kHz", met=at_least(best, 20_000),
                       note="cruise of each move, jitter = max abs(period - median) / median of STEP rising edges: "
                            + "; ".join(parts) + "; STEP is Timer1's OC1A output (CTC, set/clear on compare), "
                            "the interrupt only reloads periods; "
                            "the firmware clamps step rates at 20 kHz (kMaxStepRate)"))
    lat = latencies(run, frames, cmds)
    allv = lat["set_vacuum"] + lat["vent"]
    worst_us = max(allv) / 16
    figs.append(Figure("command latency, last byte in to action (worst)", worst_us, "us (emulated)", "", None,
                       note=f"{len(allv)} SET_VACUUM (pump on) / VENT (vent opens) frames at random phases during "
                            f"2.5-25 kHz moves; median {statistics.median(allv) / 16:.0f} us, SET_VACUUM worst "
                            f"{max(lat['set_vacuum']) / 16:.0f} us, VENT worst {max(lat['vent']) / 16:.0f} us; "
                            "ABORT to vent (target 1 ms): see the HIL group"))
    lo, hi = at_s(moves[0].start_s), at_s(moves[-1].end_s)
    passes = [c for c in run.passes if lo <= c <= hi]
    periods = [b - a for a, b in itertools.pairwise(passes)]
    figs.append(Figure("control-loop period (median)", statistics.median(periods) / 16, "us (emulated)", "", None,
                       note=f"main-loop passes (its wdr) while stepping, streaming {rate} Hz and taking commands; "
                            f"{len(periods)} passes, mean {statistics.mean(periods) / 16:.0f} us"))
    worst = max(periods) / 16
    ring = ring_samples()
    cover_us = ring * 1e6 / rate
    figs.append(Figure("control-loop period (worst)", worst, "us (emulated)",
                       f"the sample ring's {ring} samples at {rate} Hz", cover_us, "below",
                       met=at_most(worst, cover_us),
                       note="the longest pass-to-pass time in the same window (a pass that frames SAMPLES batches "
                            "while 20 kHz steps take two compare interrupts each); samples are taken by Timer0's "
                            "compare interrupt, so a pass may last as long as the ring holds samples"))
    return figs
