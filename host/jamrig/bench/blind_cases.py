"""Blind test cases for `jamrig reconcile`, generated independently of the project's simulator and analysis.

Each case pairs a *simulation* campaign (a DEM stand-in: a smooth holding-force law over vacuum with seed-to-seed
scatter, never any effect) with a *real* recording of the same law through a modelled rig (six-phase cycles, pump and
regulator, HX711 load cell holding its latest conversion, gauge noise and ripple, cycle-to-cycle grip scatter) plus
0, 1 or 2 vocabulary effects or one out-of-vocabulary effect. Written from physical descriptions only: it imports
nothing from jamrig.sim or jamrig_analysis (the package jamrig.bench.blind holds the parts; see its modules).

Vocabulary forms (each effect draws one; one magnitude is scaled to a target delta-chi2 drawn log-uniformly in
[10, 3000]):
- membrane_stretch: grip x (1 - depth * (1 - s(p))), s = exponential / rational / logistic / linear ramp above onset.
- seal_suction: + p * A(p): constant area, area growing linearly above an onset, or saturating above an onset.
- pressure_leak: lift-phase leak (constant rate, rate per mm lifted, or per N of pull) against a pump whose reserve
  falls with vacuum; the holding force follows the vacuum at release.
- pressure_offset: gauge error, regulator holds the reading: constant offset (seen when vented), gain, gain above
  an onset (both zero when vented); either sign.
- frame_compliance: spring in series with the bag, linear or progressive (stiffening); holding force unchanged, so
  only where both sides have traces.
- jamming_threshold: sharp, logistic or linear-ramp jamming above a threshold, with or without residual friction.
- packing_history: grip x (1 + g (p_prev - p) / 50 kPa) on the previous gripping cycle, the same on an exponentially
  weighted memory of earlier gripping cycles, or a saturating (tanh) gain; vented cycles are skipped.
  ("only the first cycle after a setpoint change" coincides with the one-cycle gain form and is not drawn apart.)
- load_cell_drift: zero drifts linearly from each tare, constant rate or decaying over the campaign (warm-up).
- rate_dependence: (v_real / v_sim) ** n or 1 + b ln(v_real / v_sim); only where speeds differ and the sim has traces.
- load_cell_saturation: hard clip at the limit (flat tops) or soft knee approaching it.
- vacuum_overshoot: phase-5 overshoot proportional to the setpoint or constant; the grains keep a fraction of it.
- wear: grip falls with cumulative grips, linear, exponential or saturating.

Out-of-vocabulary kinds (the analysis should answer `unexplained`):
- oov:mid_band: grip raised or lowered by a Gaussian band of vacuum centred on an interior setpoint, normal on both
  sides (not monotone over vacuum, not additive).
- oov:intermittent_slip: a random 15-40 % of gripping cycles, spread over low and high setpoints and over the run,
  slip and let go early at 10-100 % less force (bimodal, not a trend in vacuum or run order).
- oov:thermal_cycling: grip x (1 + a sin(2 pi t / P + phi)) over campaign time, 1.5-4 periods per campaign
  (never monotone in run order).
- oov:two_bags: two filled bags used alternately; every second cycle in run order holds a different fraction.
"""

from __future__ import annotations

from .blind.case import build_case, draw_case, draw_kind
from .blind.model import OOV_KINDS, VOCABULARY, BlindCase, TrueEffect

__all__ = ["OOV_KINDS", "VOCABULARY", "BlindCase", "TrueEffect", "build_case", "draw_case", "draw_kind"]
