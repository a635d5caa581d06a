"""Scripted campaign: bisect the vacuum above which the holding force collapses.

Runs on any backend through the same Session API as `jamrig run`, records every cycle into one
file, and prints the collapse vacuum. On the simulated rig the membrane-stretch effect is switched
on so that there is a collapse to find (the paper's rig collapsed above about 40 kPa).

    .venv/bin/python examples/bisect_collapse.py --out build/bisect.h5
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from jamrig.campaign import load_campaign
from jamrig.campaign.session import CycleOptions, Session

HERE = Path(__file__).resolve().parent


def holding_force_n(session: Session, vacuum_kpa: float, repeats: int) -> float:
    """Median peak force of a few repeats at one vacuum."""
    peaks = [session.run_cycle(vacuum_kpa, r, options=CycleOptions(settle_s=1.0)).peak_force_n
             for r in range(1, repeats + 1)]
    return float(np.median(peaks))


def bisect_collapse(session: Session, lo_kpa: float, hi_kpa: float, *, fraction: float = 0.5,
                    tol_kpa: float = 2.0, repeats: int = 2) -> tuple[float, list[tuple[float, float]]]:
    """Vacuum where the force first drops below `fraction` of the force at lo_kpa (the grip holds at lo)."""
    reference_n = holding_force_n(session, lo_kpa, repeats)
    seen = [(lo_kpa, reference_n)]
    while hi_kpa - lo_kpa > tol_kpa:
        mid = 0.5 * (lo_kpa + hi_kpa)
        f = holding_force_n(session, mid, repeats)
        seen.append((mid, f))
        if f < fraction * reference_n:
            hi_kpa = mid
        else:
            lo_kpa = mid
    return 0.5 * (lo_kpa + hi_kpa), seen


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backend", default="sim", choices=["sim", "serial"])
    ap.add_argument("--port")
    ap.add_argument("--out", default="build/bisect.h5")
    ap.add_argument("--lo", type=float, default=30.0, help="vacuum (kPa) where the grip holds")
    ap.add_argument("--hi", type=float, default=85.0, help="vacuum (kPa) where it has collapsed")
    ap.add_argument("--tol", type=float, default=2.0)
    ap.add_argument("--append", action="store_true", help="add to --out when it exists (its cycles are kept)")
    a = ap.parse_args(argv)
    campaign = load_campaign(HERE / "smoke.toml")
    effects = None
    if a.backend == "sim":
        from jamrig.sim import Effects
        from jamrig.sim.effects import MembraneStretch

        effects = Effects(membrane_stretch=MembraneStretch(onset_kpa=45.0, decay_kpa=5.0))
    out = Path(a.out)
    with Session.connect(a.backend, campaign, port=a.port, effects=effects) as s:
        s.open_recording(out, resume=a.append)  # leaving the session ends the file with its reason
        collapse_kpa, seen = bisect_collapse(s, a.lo, a.hi, tol_kpa=a.tol)
    for vac, f in seen:
        print(f"{vac:6.2f} kPa -> {f:7.3f} N")
    print(f"holding force collapses at {collapse_kpa:.1f} kPa vacuum (recorded in {out})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
