"""The link probe: whole smoke campaigns through the man in the middle, judged from the outside.

Each run starts a simulated rig, puts `Mitm` between it and `jamrig run --backend serial`, and then checks
with h5py alone (not jamrig's reader) what the file holds: every cycle's samples in counter order with its
gaps equal to its `samples_lost`, every sample the device sent inside a cycle either recorded or counted
lost, and no RUN_CYCLE the device executed twice. `python tests/robustness/probe.py --runs N` is the soak
(`make soak`, build/soak.json).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import h5py
import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from mitm import Mitm, MitmSpec, Outage  # noqa: E402

from jamrig.campaign import load_campaign  # noqa: E402
from jamrig.campaign.runner import run_campaign  # noqa: E402
from jamrig.sim import RigParams, SimDevice  # noqa: E402

SMOKE = HERE.parents[1] / "examples" / "smoke.toml"
SPEED = 4.0  # virtual seconds per wall second: a smoke run takes about 25 s; the watchdog runs on the wall clock


@dataclass
class Condition:
    name: str
    ber: float
    directions: tuple[str, ...] = ("to_device", "to_host")
    outages: int = 0  # outages of 0.5 to 1.5 s at random moments of the run

    def spec(self, seed: int) -> MitmSpec:
        rng = np.random.default_rng(seed)
        outs = [Outage(float(rng.uniform(2.0, 20.0)), float(rng.uniform(0.5, 1.5))) for _ in range(self.outages)]
        return MitmSpec(self.ber, self.directions, outs, seed)


CONDITIONS = {
    "ber1e-3": Condition("ber1e-3", 1e-3),
    "ber1e-2": Condition("ber1e-2", 1e-2),
    "ber1e-2+outages": Condition("ber1e-2+outages", 1e-2, outages=2),
}


@dataclass
class Outcome:
    condition: str
    seed: int
    ended: str
    completed: bool
    wall_s: float
    cycles_complete: int = 0
    samples_recorded: int = 0
    samples_lost_counted: int = 0
    samples_uncounted: int = 0  # sent inside a recorded cycle, neither recorded nor counted lost
    samples_recorded_twice: int = 0
    executed_twice: int = 0  # RUN_CYCLEs the device executed more than once
    file_ok: bool = True
    problems: list[str] = field(default_factory=list)
    damage: dict = field(default_factory=dict)


def check_file(path: Path, sent: list[int], out: Outcome) -> None:
    """h5py only: the file opens, each cycle is consistent, and each loss inside a cycle was counted."""
    sent_set = Counter(sent)
    try:
        with h5py.File(path, "r") as f:
            out.ended = str(f.attrs.get("ended", out.ended))
            for name in sorted(f["cycles"]):
                g = f["cycles"][name]
                lengths = {len(g[c]) for c in g if isinstance(g[c], h5py.Dataset) and c != "events"}
                if len(lengths) != 1:
                    out.problems.append(f"{name}: columns of lengths {sorted(lengths)}")
                    continue
                if g.attrs["status"] != "complete":
                    continue
                out.cycles_complete += 1
                counters = g["sample_counter"][()].astype(np.int64)
                if len(counters) == 0:
                    continue
                out.samples_recorded += len(counters)
                out.samples_lost_counted += int(g.attrs["samples_lost"])
                steps = np.diff(counters)
                out.samples_recorded_twice += int(np.sum(steps <= 0))
                span = int(counters[-1] - counters[0] + 1)
                if span - len(np.unique(counters)) != int(g.attrs["samples_lost"]):
                    out.problems.append(f"{name}: {span - len(counters)} gaps, samples_lost says "
                                        f"{int(g.attrs['samples_lost'])}")
                really_sent = sum(1 for c in range(int(counters[0]), int(counters[-1]) + 1) if sent_set[c])
                missing = really_sent - len(np.unique(counters))
                out.samples_uncounted += max(0, missing - int(g.attrs["samples_lost"]))
    except (OSError, KeyError) as exc:
        out.file_ok = False
        out.problems.append(f"h5py cannot read the file: {exc}")


def run_once(cond: Condition, seed: int, workdir: Path) -> Outcome:
    campaign = load_campaign(SMOKE)
    rig = asdict(campaign.rig)
    dev = SimDevice(RigParams(**rig), seed=seed, max_speed_factor=SPEED, idle_speed_factor=SPEED)
    mitm = Mitm(dev.start(), cond.spec(seed))
    out_path = workdir / f"{cond.name}-{seed}.h5"
    t0 = time.monotonic()
    mitm.start()
    try:
        try:
            result = run_campaign(campaign, out_path, backend="serial", port=mitm.port, seed=seed)
            ended = result.ended
        except Exception as exc:  # the probe records how a run failed; it never stops the soak
            ended = f"error: {type(exc).__name__}: {exc}"
        outcome = Outcome(cond.name, seed, ended, ended == "complete", time.monotonic() - t0)
        executed = Counter(t.cycle_id for t in dev.firmware.cycle_truths)
        outcome.executed_twice = sum(n - 1 for n in executed.values() if n > 1)
    finally:
        mitm.stop()
        dev.stop()
    if out_path.exists():
        check_file(out_path, mitm.sent_counters, outcome)
    else:
        outcome.file_ok = False
        outcome.problems.append("no recording")
    outcome.damage = {k: asdict(v) for k, v in mitm.damage.items()}
    return outcome


def summarise(outcomes: list[Outcome]) -> dict:
    by: dict[str, dict] = {}
    for o in outcomes:
        s = by.setdefault(o.condition, {"tried": 0, "completed": 0, "samples_lost_counted": 0,
                                        "samples_uncounted": 0, "samples_recorded_twice": 0, "executed_twice": 0,
                                        "files_unreadable": 0, "ended": Counter()})
        s["tried"] += 1
        s["completed"] += int(o.completed)
        s["samples_lost_counted"] += o.samples_lost_counted
        s["samples_uncounted"] += o.samples_uncounted
        s["samples_recorded_twice"] += o.samples_recorded_twice
        s["executed_twice"] += o.executed_twice
        s["files_unreadable"] += int(not o.file_ok)
        s["ended"][o.ended.split(":")[0] if not o.completed else "complete"] += 1
    for s in by.values():
        s["completed_fraction"] = s["completed"] / s["tried"]
        s["ended"] = dict(s["ended"])
    return by


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20, help="runs per condition")
    ap.add_argument("--conditions", default=",".join(CONDITIONS), help="comma-separated: " + ", ".join(CONDITIONS))
    ap.add_argument("--jobs", type=int, default=1, help="runs at once, each in its own process")
    ap.add_argument("--out", default="build/soak.json")
    a = ap.parse_args(argv)
    names = a.conditions.split(",")
    unknown = [n for n in names if n not in CONDITIONS]
    if unknown:
        ap.error(f"unknown condition(s) {', '.join(unknown)}; choose from {', '.join(CONDITIONS)}")
    outcomes: list[Outcome] = []
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(max_workers=a.jobs) as pool:
        futures = [pool.submit(run_once, CONDITIONS[name], seed, Path(tmp)) for name in names for seed in range(a.runs)]
        for fut in as_completed(futures):
            o = fut.result()
            outcomes.append(o)
            print(f"soak: {o.condition} seed {o.seed}: {o.ended[:100]} ({o.wall_s:.1f} s)"
                  + (f" problems: {o.problems}" if o.problems else ""), flush=True)
    outcomes.sort(key=lambda o: (names.index(o.condition), o.seed))
    report = {"summary": summarise(outcomes), "runs": [asdict(o) for o in outcomes]}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(report, indent=2) + "\n")
    for name, s in report["summary"].items():
        print(f"soak: {name}: {s['completed']}/{s['tried']} complete, {s['samples_lost_counted']} samples lost "
              f"(all counted: {s['samples_uncounted'] == 0}), executed twice {s['executed_twice']}")
    print(f"soak: wrote {a.out}")
    return 0


if __name__ == "__main__":
    with contextlib.suppress(KeyboardInterrupt):
        sys.exit(main())
