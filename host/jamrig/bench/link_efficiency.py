"""Link efficiency for `make bench`: the firmware in simavr streaming at 115200 and 1,000,000 baud, loss counted."""

from __future__ import annotations

import dataclasses
import itertools
from concurrent.futures import ThreadPoolExecutor

from jamrig.bench.figure import Figure, at_least, at_most
from jamrig.hil.timing import (
    BASE_CONFIG,
    F_CPU,
    TimingRun,
    as_host_sends,
    at_s,
    build_timing,
    device_info,
    firmware_elf,
    frame,
    ring_samples,
    run_timing,
)
from jamrig.protocol import messages as m

BAUDS = (115200, 1_000_000)
EMULATED_S = 600.0  # 10 emulated minutes per baud rate; both run in parallel, about 9 wall minutes
SAMPLE_BYTES = len(m.Sample(t_us=0, position_steps=0, vacuum_pa=0, load_counts=0, phase=0, flags=0).pack())
TARGET = 0.80


@dataclasses.dataclass(frozen=True)
class Stream:
    baud: int
    rate_hz: int  # the image's INFO max_sample_rate_hz
    above_cap_nak: bool  # SET_CONFIG one above the INFO maximum was refused
    samples: int
    useful_bps: float
    wire_bps: float
    gaps: int
    dropped: int
    frame_errors: int
    window_s: float
    byte_cycles: int
    wall_s: float
    pass_max_us: float  # the longest control-loop pass of the run
    passes: int

    @property
    def lost(self) -> int:
        return self.gaps + self.dropped + self.frame_errors


def stream(baud: int, seconds: float | None = None) -> Stream:
    """SET_CONFIG one above the image's INFO maximum rate (expect a NAK), then at the maximum; runs
    `seconds` and counts what the host's link layer decodes from the UART bytes between the first and
    last SAMPLES frame."""
    seconds = EMULATED_S if seconds is None else seconds
    elf = firmware_elf(baud)
    rate = device_info(elf).max_sample_rate_hz
    at_max = dataclasses.replace(BASE_CONFIG, sample_rate_hz=rate)
    script = [(at_s(0.05), frame(m.SetConfig(config=dataclasses.replace(at_max, sample_rate_hz=rate + 1)), 1)),
              (at_s(0.10), frame(m.SetConfig(config=at_max), 2))]
    run: TimingRun = run_timing(elf, seconds, as_host_sends(script, seconds), quiet=True)
    frames = run.frames()
    replies = {f.seq: f.message for _, f in frames if not isinstance(f.message, m.Samples)}
    if not isinstance(replies.get(2), m.Ack):
        raise AssertionError(f"{baud} baud: SET_CONFIG at {rate} Hz answered {replies.get(2)}")
    start = at_s(0.2)  # after the change to the maximum rate
    samples = [(c, f.message) for c, f in frames if isinstance(f.message, m.Samples) and c >= start]
    if len(samples) < 2:
        raise AssertionError(f"{baud} baud: {len(samples)} SAMPLES frames")
    gaps = 0
    expected = None
    for _, s in samples:
        if expected is not None:
            gaps += (s.first_counter - expected) % 2**32
        expected = s.first_counter + len(s.samples)
    t0, t1 = samples[0][0], samples[-1][0]
    window = (t1 - t0) / F_CPU
    n = sum(len(s.samples) for _, s in samples[1:])  # the samples that arrived inside the window
    wire = sum(len(b) + 1 for b in run.tx.split(b"\x00")[:-1])  # everything sent, replies included
    return Stream(baud=baud, rate_hz=rate, above_cap_nak=isinstance(replies.get(1), m.Nak), samples=n,
                  useful_bps=n * SAMPLE_BYTES / window, wire_bps=wire / seconds, gaps=gaps,
                  dropped=samples[-1][1].dropped_total - samples[0][1].dropped_total,
                  frame_errors=run.frame_errors(), window_s=window, byte_cycles=run.byte_cycles, wall_s=run.wall_s,
                  pass_max_us=run.pass_max_cycles / 16, passes=run.pass_count)


CYCLE_S = 600.0  # emulated seconds of the cycle-like script: ten minutes
CYCLE_PERIOD_S = 24.0  # one cycle's moves


def cycle_script(rate_hz: int) -> list[tuple[int, bytes]]:
    """What cycles ask of the firmware besides telemetry, every CYCLE_PERIOD_S for CYCLE_S: HOME (5 mm/s,
    2 kHz steps), a 30 mm move down at 10 mm/s (4 kHz), a 10 mm lift at 1 mm/s (400 Hz), GET_STATUS twice a
    second, and the host's HEARTBEAT ten times a second throughout."""
    config = dataclasses.replace(BASE_CONFIG, sample_rate_hz=rate_hz, home_speed_um_s=5000)
    seq = 0

    def nxt() -> int:
        nonlocal seq
        seq += 1
        return seq

    out = [(at_s(0.05), frame(m.SetConfig(config=config), nxt()))]
    t0 = 0.1
    while t0 + CYCLE_PERIOD_S <= CYCLE_S:
        out += [(at_s(t0), frame(m.Home(), nxt())),
                (at_s(t0 + 5.0), frame(m.Move(target_um=30000, speed_um_s=10000), nxt())),
                (at_s(t0 + 10.0), frame(m.Move(target_um=20000, speed_um_s=1000), nxt()))]
        out += [(at_s(t0 + k / 2), frame(m.GetStatus(), nxt())) for k in range(int(2 * CYCLE_PERIOD_S))]
        t0 += CYCLE_PERIOD_S
    return as_host_sends(out, CYCLE_S)


@dataclasses.dataclass
class CycleRun:
    received: int  # samples in SAMPLES frames after the configuration
    lost: int  # samples missing between them (the firmware's counters)
    refused: int  # NAKs and FAULTs: commands the script's cycles did not get done


def cycle_losses(baud: int, rate_hz: int) -> CycleRun:
    """Samples received and lost over the cycle-like script at rate_hz."""
    run = run_timing(firmware_elf(baud), CYCLE_S, cycle_script(rate_hz), quiet=True)
    decoded = run.frames()
    frames = [f.message for c, f in decoded if isinstance(f.message, m.Samples) and c >= at_s(0.2)]
    lost = sum((b.first_counter - (a.first_counter + len(a.samples))) % 2**32 for a, b in itertools.pairwise(frames))
    refused = sum(isinstance(f.message, (m.Nak, m.Fault)) for _, f in decoded)
    return CycleRun(sum(len(f.samples) for f in frames[1:]), lost, refused)


def figures() -> list[Figure]:
    build_timing()  # once, before the runs go in parallel
    for baud in BAUDS:
        firmware_elf(baud)
    with ThreadPoolExecutor(len(BAUDS)) as pool:
        got = list(pool.map(stream, BAUDS))
    out: list[Figure] = []
    for s in got:
        line = s.baud / 10
        actual = F_CPU / s.byte_cycles
        out.append(Figure(
            f"link efficiency at {s.baud} baud", s.useful_bps / line, "useful B/s / (baud/10)",
            "target 0.80", TARGET, ">= 0.80", met=at_least(s.useful_bps / line, TARGET),
            note=f"{s.samples} samples x {SAMPLE_BYTES} B in {s.window_s:.1f} emulated s at {s.rate_hz} Hz = "
                 f"{s.useful_bps:.0f} B/s of {line:.0f}; wire {s.wire_bps:.0f} B/s, framing efficiency "
                 f"{s.useful_bps / s.wire_bps:.3f}; the UART runs at {actual:.0f} B/s (UBRR0 rounding); the rate "
                 f"is the image's INFO max_sample_rate_hz, 93 % of the line in full frames "
                 f"({s.rate_hz + 1} Hz NAKed: {s.above_cap_nak})"))
    for s in got:
        out.append(Figure(
            f"max sample rate with zero loss at {s.baud} baud", float(s.rate_hz if s.lost == 0 else 0), "Hz",
            "INFO max_sample_rate_hz", float(s.rate_hz), "zero loss", met=s.lost == 0,
            note=f"{s.window_s:.1f} emulated s measured ({s.wall_s:.0f} s wall); gaps {s.gaps}, "
                 f"dropped {s.dropped}, frame errors {s.frame_errors}; higher rates are NAKed by SET_CONFIG"))
    def lossless_in_cycles(s: Stream) -> tuple[int, list[str]]:
        parts = []
        for rate in [s.rate_hz] + [r for r in (4000, 3600, 3000) if r < s.rate_hz]:
            c = cycle_losses(s.baud, rate)
            parts.append(f"{rate} Hz: {c.lost} of {c.received + c.lost} lost, {c.refused} commands refused")
            if c.lost == 0:
                return rate, parts
        return 0, parts

    with ThreadPoolExecutor(len(got)) as pool:
        cycles = list(pool.map(lossless_in_cycles, got))
    for s, (lossless, parts) in zip(got, cycles, strict=True):
        out.append(Figure(
            f"max sample rate with zero loss during a cycle-like script at {s.baud} baud", float(lossless), "Hz",
            "INFO max_sample_rate_hz", float(s.rate_hz), "= INFO maximum", met=lossless == s.rate_hz,
            note=f"{CYCLE_S:g} emulated s of {CYCLE_PERIOD_S:g} s cycles: HOME at 2 kHz steps, a move at 4 kHz, a "
                 f"lift at 400 Hz, GET_STATUS twice and HEARTBEAT ten times a second; {'; '.join(parts)} (losses "
                 "are counted by the firmware and the host, never silent)"))
    ring = ring_samples()
    for s in got:
        cover_us = ring * 1e6 / s.rate_hz
        out.append(Figure(
            f"control-loop pass (worst) streaming {s.rate_hz} Hz at {s.baud} baud", s.pass_max_us, "us (emulated)",
            f"the sample ring's {ring} samples at {s.rate_hz} Hz", cover_us, "below", met=at_most(s.pass_max_us,
                                                                                                cover_us),
            note=f"longest of {s.passes} passes in the same run; samples are taken by Timer0's compare interrupt, "
                 f"so a pass may last as long as the ring holds samples without losing one"))
    return out
