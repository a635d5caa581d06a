"""Choose the explanation: every family's best form, pairs of families, and the rules that name one, two or none.

Score of a model = BIC of the peak forces (chi-square + effective df x ln n) - the chi-square of the trace
signals it explains (each trace feature at >= EVIDENCE_CREDIT_Z a family shows, z^2 capped; those any change of
the grip moves only when detected) - a prior for rate dependence when
the lift speeds differ + PAIR_PENALTY per effect beyond the first. The best-scoring model is named when its
detection score (BIC with only the detected trace evidence, no prior) gains >= BIC_MIN_GAIN over the simulation as
is, it predicts held-out setpoints and repeats at least as well, and leaves no structured residual (no slipping
cycles among them); a model that leaves structure but explains most of the mismatch is named with that caveat
(its structure located). When pairs fit equally well (within BIC_AMBIGUOUS) and all share one effect, that
effect is named alone (it must still gain BIC_MIN_GAIN and cross-validate), with the caveat that a second effect
is needed but not identified, and the rest goes to the labelled non-parametric discrepancy. Otherwise the verdict
is `unexplained` (a reference shape that fits as well as any family, rival models that share no effect, or
nothing that fits) or, without enough data to test or with wear and a vacuum shape confounded by the run order,
`insufficient_data`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd
from scipy.optimize import isotonic_regression
from scipy.stats import spearmanr

from jamrig_analysis.reconcile.align import VENTED_KPA, Aligned, median_noise_n
from jamrig_analysis.reconcile.candidates import CANDIDATES, REFERENCES, Family
from jamrig_analysis.reconcile.context import ModelContext, State
from jamrig_analysis.reconcile.fit import ModelFit, cross_validate, fit_model, predict
from jamrig_analysis.reconcile.locate import (
    LOW_TAIL_Z,
    Signal,
    alternation_z,
    cycle_signals,
    detection_level,
    detection_limit,
    lack_of_fit_z,
    low_tail_z,
    p_to_z,
    serial_z,
    summary_signal,
)

BIC_MIN_GAIN = 10.0
BIC_AMBIGUOUS = 2.0
# a second effect, wear against a change with vacuum, when the setpoints ran in vacuum order: the two are
# confounded, and a difference short of "strong" evidence (Kass and Raftery's 6) says more about the forms than
# the physics
BIC_CONFOUNDED = 6.0
# a family that needs a cycle-level signature (history, wear) is fitted where it reaches this significance, below
# detection: with random order a packing memory also tilts the per-setpoint means (each setpoint's earlier vacuum
# averages to the campaign's), which is most of its signal, and its within-setpoint part is what tells it from a
# vacuum shape; the fit then has to win on the force like any other
REQUIRED_SIGNAL_Z = 2.5
ABSENT_Z = 2.0  # a required trace signature below detection but at least this strong (its way) is not absent
SIGNATURE_MARGIN = 2.0  # a shaped family must beat the uniform gain by this much
PAIR_PENALTY = 10.0  # a second effect must gain as much as a first one
MEASURED_MARGIN = 10.0  # a form measured on the traces is kept unless a fitted form beats it by this much
FLEXIBLE_MARGIN = 4.0  # a parametric law is kept unless a flexible curve beats it by this much
STRUCTURE_Z = 3.5
TREND_Z = 3.5
SERIAL_Z = 3.5
CANCEL_RATIO = 1.5  # an effect of a pair alone changing the force this much more than the pair: they cancel
EXPLAINED_SHARE = 0.9  # named with a caveat when it explains this share of the excess chi-square ...
CAVEAT_Z = 5.0  # ... and what it leaves is below this significance
EVIDENCE_Z_CAP = 25.0
EVIDENCE_CREDIT_Z = 3.0
GRIP_MOVED_FEATURES = frozenset({"grip_stiffness_n_per_mm", "chord_stiffness_n_per_mm", "saturated_peaks",
                                 "peak_plateau_fraction"})
RATE_PRIOR = 6.0
ORDER_CONFOUNDED_RHO = 0.8  # run order this correlated with vacuum confounds wear with a vacuum shape
POOL = 3  # pairs are also tried among the next best singles up to this rank
SHAPED = ("membrane_stretch", "jamming_threshold")
MONOTONE_VIOLATION_CHI2 = 25.0  # a shaped family's direction in vacuum contradicted at 5 sigma
POWER_SHARE = 0.5  # `none` needs the power to see a change of this share of the grip at some setpoint
UNJAMMED_RATIO = 0.6  # at the lowest gripping setpoint a threshold leaves at most this share of the grip
SATURATION_NEAR = 0.9  # cycles a fitted saturation holds within this share of its limit ...
SATURATION_TOL = 0.02  # ... and readings above the limit by more than this share of it (or 3 noise sigmas) ...
SATURATION_ABOVE_MIN = 3  # ... at least this many ...
SATURATION_ABOVE_SHARE = 0.1  # ... and this share of those cycles contradict the saturation
CENSORED_SHARE = 0.5  # a setpoint with this share of its repeats at the load cell's limit is censored as a whole


@dataclass
class FamilyFit:
    """One family on these data: every form tried and the best one (or why none could be tried)."""

    family: Family
    forms: list[ModelFit] = field(default_factory=list)
    evidence_z: float = 0.0
    credit_z: float = 0.0
    excluded: str | None = None
    signature_failed: str | None = None  # alone, its shape is not there (e.g. a uniform gain fits as well)

    @property
    def best(self) -> ModelFit | None:
        """The form with the lowest BIC; a form measured on the traces unless a fitted one is clearly better, and a
        parametric law unless a flexible curve is clearly better."""
        if not self.forms:
            return None
        best = min(self.forms, key=lambda f: f.bic)
        meas = [f for f in self.forms if all(t.measured for t in f.terms)]
        if meas:
            m = min(meas, key=lambda f: f.bic)
            if m.bic <= best.bic + MEASURED_MARGIN:
                return m
        laws = [f for f in self.forms if not any(t.flexible for t in f.terms)]
        if laws and best not in laws:
            law = min(laws, key=lambda f: f.bic)
            if law.bic <= best.bic + FLEXIBLE_MARGIN:
                return law  # a physical law extrapolates; a monotone curve only where the data ask for it
        return best


@dataclass
class Choice:
    """The verdict and what it rests on."""

    verdict: str  # none | insufficient_data | unexplained | named
    model: ModelFit | None
    none_fit: ModelFit
    families: dict[str, FamilyFit]
    ranked: list[tuple[float, ModelFit]]
    reasons: list[str] = field(default_factory=list)
    caveats: list[str] = field(default_factory=list)
    needs: list[str] = field(default_factory=list)
    structure_z: float = float("nan")
    trend_z: float = float("nan")
    scores: dict[str, float] = field(default_factory=dict)
    leaves_structure: bool = False  # named with the caveat that structure remains (a discrepancy is added)


def evidence_z(fam: Family, signals: list[Signal], credit: bool = False) -> float:
    """Significance of the trace signals the family shows (in its direction): the largest detected one, or, where
    the family shows in several features measured in different phases (drift: the pre-contact slope and the force
    after the release), their Stouffer combination when that reaches the detection level; 0 when neither does.

    credit: the evidence a model earns in the score instead. Among models that explain a detected mismatch, a
    trace signal is likelihood for the family that predicts it down to EVIDENCE_CREDIT_Z; features that any change
    of the grip also moves (stiffness, peaks at one level) count only when detected."""
    def counts(s: Signal) -> bool:
        if not credit or s.feature in GRIP_MOVED_FEATURES:
            return s.detected
        return s.significance >= EVIDENCE_CREDIT_Z

    shown = [s for s in signals if s.feature in fam.evidence
             and (fam.evidence_sign == 0.0 or s.direction == fam.evidence_sign)]
    level = EVIDENCE_CREDIT_Z if credit else max((detection_level(s.feature) for s in shown), default=0.0)
    zs = [s.significance for s in shown if counts(s)]
    best = float(max(zs)) if zs else 0.0
    if len(shown) > 1 and len({s.phase for s in shown}) == len(shown):
        combined = float(abs(sum(s.significance * s.direction for s in shown)) / np.sqrt(len(shown)))
        if combined >= level:
            best = max(best, combined)
    return best


def signature_z(fam: Family, signals: list[Signal]) -> float:
    """Largest significance of the family's trace features in its direction, detected or not."""
    zs = [s.significance for s in signals if s.feature in fam.evidence
          and (fam.evidence_sign == 0.0 or s.direction == fam.evidence_sign)]
    return float(max(zs)) if zs else 0.0


def _penalised_bic(fit: ModelFit, fams: dict[str, FamilyFit], credit: bool) -> float:
    """BIC with the per-effect penalty, minus the squared trace evidence of the model's families (their credit,
    or only what is detected)."""
    s = fit.bic + PAIR_PENALTY * max(len(fit.terms) - 1, 0)
    for name in set(fit.families):
        ff = fams.get(name)
        if ff is not None:
            s -= min(ff.credit_z if credit else ff.evidence_z, EVIDENCE_Z_CAP) ** 2
    return s


def score(fit: ModelFit, fams: dict[str, FamilyFit], ctx: ModelContext, credit: bool = True) -> float:
    """BIC minus the explained trace evidence, with the rate prior and the per-effect penalty: the choice among
    models of a detected mismatch (credit=False: with only the detected trace evidence)."""
    s = _penalised_bic(fit, fams, credit=credit)
    if "rate_dependence" in fit.families and ctx.lift_speed_z >= 5.0:
        s -= RATE_PRIOR  # the lift speeds differ: a force that depends on speed is expected (alone or in a pair)
    return s


def detection_score(fit: ModelFit, fams: dict[str, FamilyFit]) -> float:
    """The score that decides whether a model explains anything at all: BIC minus only the detected trace
    evidence, with the per-effect penalty and no prior (the choice's credit and prior rank models, they do not
    make an effect)."""
    return _penalised_bic(fit, fams, credit=False)


def structure_z(al: Aligned, pred: np.ndarray, df: float = 0.0, sigma_real: np.ndarray | None = None,
                keep: np.ndarray | None = None) -> float:
    """Peak-force mismatch left after a correction, in sigma (the located summary and history tests, and the
    pooled lack-of-fit test when the recording's scatter is given), over the cycles in keep (all by default)."""
    if keep is not None and not keep.any():
        return 0.0  # nothing measured is left to test
    if keep is not None and not keep.all():
        al = replace(al, cycles=al.cycles[keep].reset_index(drop=True))
        pred = pred[keep]
        sigma_real = None if sigma_real is None else sigma_real[keep]
    resid = al.cycles["peak_force_n"].to_numpy(dtype=np.float64) - pred
    sub = replace(al, cycles=al.cycles.assign(residual_n=resid))
    history = next(s for s in cycle_signals(al, resid) if s.feature == "peak_force_history")
    lof = lack_of_fit_z(al, pred, df, sigma_real) if sigma_real is not None else 0.0
    return max(summary_signal(sub).significance, history.significance, lof)


def clipped_cycles(al: Aligned, signals: list[Signal]) -> np.ndarray:
    """The cycles whose peak lies at the level the peaks pile up at (the ties of a detected saturated_peaks)."""
    y = al.cycles["peak_force_n"].to_numpy(dtype=np.float64)
    ties = next((s for s in signals if s.feature == "saturated_peaks"), None)
    if ties is None or not ties.detected:
        return np.zeros(y.size, dtype=bool)
    top = ties.per_setpoint.iloc[0]
    return (al.cycles["setpoint_kpa"].to_numpy() > VENTED_KPA) & (y >= top["level_n"] - top["tol_n"])


def censored_cycles(al: Aligned, signals: list[Signal]) -> np.ndarray:
    """The cycles that read the load cell's limit (clipped_cycles), and every cycle of a setpoint where at least
    CENSORED_SHARE of them do: such a setpoint is censored as a whole, its few repeats below the limit being the
    low side of its scatter, not its mean (where most read below the limit, their mean still measures the grip)."""
    sp = al.cycles["setpoint_kpa"].to_numpy()
    clipped = clipped_cycles(al, signals)
    share = pd.Series(clipped).groupby(sp).transform("mean").to_numpy()
    return clipped | (share >= CENSORED_SHARE)


def trend_z(al: Aligned, resid: np.ndarray, sigma: np.ndarray) -> float:
    """Trend of the residuals with run order (wear): rank correlation and the within-setpoint run-order test."""
    run = al.cycles["run_index"].to_numpy()
    if np.ptp(resid / sigma) == 0:
        return 0.0
    rho, p = spearmanr(run, resid / sigma)
    rank = 0.0 if not np.isfinite(p) else p_to_z(float(p) / 2.0) * (1.0 if np.isfinite(rho) else 0.0)
    within = next(s for s in cycle_signals(al, resid) if s.feature == "peak_force_run_order").significance
    return max(rank, within)


def order_rank_correlation(ctx: ModelContext) -> float:
    """Rank correlation of the gripping cycles' run order with their vacuum (0 when it cannot be computed)."""
    g = ctx.gripping
    if int(g.sum()) < 4 or np.ptp(ctx.pressure_kpa[g]) == 0:
        return 0.0
    rho = spearmanr(ctx.run_index[g], ctx.pressure_kpa[g])[0]
    return float(rho) if np.isfinite(rho) else 0.0


def order_follows_vacuum(ctx: ModelContext) -> bool:
    """The setpoints ran in (nearly) monotone order, one block after another: a change with use is then also a
    change with vacuum, and the within-setpoint run-order test sees only each block's short stretch of it. Wear is
    fitted without its run-order signature there, to compete with the vacuum-shaped families on the force."""
    return abs(order_rank_correlation(ctx)) >= ORDER_CONFOUNDED_RHO


def fit_families(ctx: ModelContext, y: np.ndarray, sigma: np.ndarray, signals: list[Signal]) -> dict[str, FamilyFit]:
    """Every usable form of every family (and of the reference shapes)."""
    available = {s.feature for s in signals}
    out: dict[str, FamilyFit] = {}
    for fam in (*CANDIDATES, *REFERENCES):
        ff = FamilyFit(fam, evidence_z=evidence_z(fam, signals), credit_z=evidence_z(fam, signals, credit=True))
        out[fam.name] = ff
        why = fam.unusable_reason(ctx)
        if why is None and fam.requires_signal and not any(
                s.significance >= REQUIRED_SIGNAL_Z for s in signals if s.feature in fam.requires_signal) and not (
                "peak_force_run_order" in fam.requires_signal and order_follows_vacuum(ctx)):
            why = f"its cycle-level signature ({' or '.join(fam.requires_signal)}) is not detected"
        if why is None and fam.evidence_required and ctx.has_real_traces and ff.evidence_z == 0.0:
            shown = [e for e in fam.evidence if e in available]
            if shown and signature_z(fam, signals) < ABSENT_Z:
                why = f"its trace signature ({', '.join(shown)}) is absent from the recording"
        if why is not None:
            ff.excluded = why
            continue
        terms = fam.build(ctx)
        if fam.measured_when_seen and ff.evidence_z > 0 and any(t.measured for t in terms):
            terms = [t for t in terms if t.measured]  # the traces measure it: no form fitted to the force instead
        for term in terms:
            try:
                ff.forms.append(fit_model((term,), ctx, y, sigma))
            except RuntimeError:
                continue
    return out


def monotone_violation_chi2(al: Aligned, increasing: bool, censored: np.ndarray | None = None) -> float:
    """How far the recording's grip ratio (peak force over the simulation's, both above the no-grip level, mean
    per gripping setpoint) departs from any curve monotone in vacuum in that direction: the weighted chi-square
    to its isotonic regression (scipy), each setpoint weighted by its standard error (its own repeat scatter,
    at least half the pooled one). Censored cycles (a load cell's limit: a lower bound on the grip, not a
    reading of it) are left out. 0 with fewer than three setpoints of two cycles."""
    c = al.cycles
    grip = (c["sim_force_n"] - al.curve.no_grip_n).to_numpy(dtype=np.float64)
    ok = (c["setpoint_kpa"].to_numpy() > VENTED_KPA) & (grip > 0)
    if censored is not None:
        ok &= ~censored
    d = pd.DataFrame({"sp": c["setpoint_kpa"].to_numpy()[ok],
                      "r": (c["peak_force_n"].to_numpy()[ok] - al.curve.no_grip_n) / grip[ok]})
    g = d.groupby("sp")["r"].agg(["mean", "std", "count"])
    g = g[g["count"] >= 2]
    if len(g) < 3:
        return 0.0
    pooled = float(np.sqrt(np.nanmean(g["std"].to_numpy() ** 2)))
    if not np.isfinite(pooled) or pooled <= 0:
        return 0.0
    se = np.maximum(g["std"].fillna(pooled).to_numpy(), 0.5 * pooled) / np.sqrt(g["count"].to_numpy())
    w = 1.0 / se**2
    m = g["mean"].to_numpy()
    iso = isotonic_regression(m, weights=w, increasing=increasing).x
    return float(np.sum(w * (m - iso) ** 2))


def direction_contradicted(ff: FamilyFit, al: Aligned, censored: np.ndarray) -> str | None:
    """Why a shaped family cannot be part of any explanation: the recording's grip ratio, on the cycles the load
    cell measured (not censored), rises with vacuum where stretch only lets it fall, or falls where a threshold
    only lets it rise (a dip in a band of vacuum is neither); None when it does not."""
    if ff.family.name not in SHAPED:
        return None
    rising = ff.family.name == "jamming_threshold"
    violation = monotone_violation_chi2(al, increasing=rising, censored=censored)
    if violation < MONOTONE_VIOLATION_CHI2:
        return None
    return (f"the recording's grip ratio {'falls' if rising else 'rises'} with vacuum where this effect only lets it "
            f"{'rise' if rising else 'fall'} (chi-square {violation:.0f} to the nearest monotone curve)")


def _sensor_readings(fit: ModelFit, ctx: ModelContext, force_n: np.ndarray) -> np.ndarray:
    """What a fitted sensor-stage form reads for each cycle's force."""
    (term,) = fit.terms
    st = State.start(ctx)
    st.force_n = force_n
    term.apply(fit.theta, ctx, st)
    return np.asarray(st.force_n, dtype=np.float64)


def saturation_contradicted(ff: FamilyFit, al: Aligned, ctx: ModelContext) -> str | None:
    """Why a load-cell saturation cannot be part of any explanation: a saturating load cell never reads above
    its limit, whatever else changes the grip (a loss only lowers what reaches it, a gain is clipped too). Repeats
    reading above the highest reading any of its fitted forms can give (the level the peaks pile up at, where
    they do), by more than the load cell's noise and a share of the limit, contradict it (at least
    SATURATION_ABOVE_MIN of them and SATURATION_ABOVE_SHARE of the cycles the best form holds near its limit);
    None when they do not."""
    if ff.family.name != "load_cell_saturation" or ff.best is None:
        return None
    force_in = ctx.curve.force_n(ctx.pressure_kpa)
    huge = np.full_like(force_in, 1e3 * max(float(force_in.max()), 1.0))
    cap = max(float(np.max(_sensor_readings(f, ctx, huge))) for f in ff.forms if len(f.terms) == 1)
    y = al.cycles["peak_force_n"].to_numpy(dtype=np.float64)
    grip = (al.cycles["setpoint_kpa"] > VENTED_KPA).to_numpy()
    near = grip & (ff.best.prediction >= SATURATION_NEAR * cap)
    tol = max(3.0 * median_noise_n(al.cycles, 0.0), SATURATION_TOL * cap)
    above = grip & (y > cap + tol)
    n_above = int(above.sum())
    if n_above < SATURATION_ABOVE_MIN or n_above < SATURATION_ABOVE_SHARE * max(int(near.sum()), 1):
        return None
    return (f"{n_above} repeats read above the highest reading this saturation allows ({cap:.3g} N), by up to "
            f"{float(np.max(y[above]) - cap):.3g} N: a saturated load cell never reads above its limit")


def _signature_ok(ff: FamilyFit, fams: dict[str, FamilyFit], ctx: ModelContext) -> str | None:
    """A shaped family (falling or rising with vacuum) must beat a uniform gain: else its shape is not there.
    A jamming threshold must also leave (nearly) no grip at some gripping setpoint: below the threshold."""
    if ff.family.name not in SHAPED or ff.best is None:
        return None
    if ff.family.name == "jamming_threshold":
        grip = ctx.curve.force_n(ctx.pressure_kpa) - ctx.curve.no_grip_n
        ok = ctx.gripping & (grip > 0)
        ratio = (ff.best.prediction[ok] - ctx.curve.no_grip_n) / grip[ok]
        if ratio.size and float(ratio.min()) > UNJAMMED_RATIO:
            return (f"no gripping setpoint is below the threshold (the fitted grip keeps at least "
                    f"{float(ratio.min()):.0%} of the simulation's everywhere)")
    gain = fams["uniform_gain"].best
    if gain is not None and ff.best.bic > gain.bic - SIGNATURE_MARGIN:
        return (f"a uniform gain fits as well (BIC {gain.bic - ff.best.bic:+.1f}): the grip does not "
                f"{'fall' if ff.family.name == 'membrane_stretch' else 'rise'} with vacuum as this effect requires")
    return None


def _pair_fit(a: FamilyFit, b: FamilyFit, ctx: ModelContext, y: np.ndarray, sigma: np.ndarray) -> ModelFit | None:
    fa, fb = a.best, b.best
    if fa is None or fb is None:
        return None
    terms = (*fa.terms, *fb.terms)
    # b either as fitted alone, or from its own first start (alone it absorbed what a explains)
    starts = [np.concatenate([fa.theta, fb.theta]), np.concatenate([fa.theta, *(t.starts[0] for t in fb.terms)])]
    try:
        return fit_model(terms, ctx, y, sigma, starts=starts)
    except RuntimeError:
        return None


def cancels(pair: ModelFit, fams: dict[str, FamilyFit], ctx: ModelContext, sigma: np.ndarray) -> bool:
    """Two force-fitted effects that mostly cancel each other (either one alone, at its parameters in the pair,
    changes the force far more than the pair does) describe a shape neither has, not two effects: such a pair
    is not an explanation. An effect backed by its own trace evidence is not fitted freely and is exempt."""
    if len(pair.terms) != 2 or any(fams[f].evidence_z > 0 for f in pair.families):
        return False
    base = predict((), np.zeros(0), ctx)
    total = float(np.linalg.norm((pair.prediction - base) / sigma))
    k = 0
    for t in pair.terms:
        alone = float(np.linalg.norm((predict((t,), pair.theta[k : k + t.size], ctx) - base) / sigma))
        if alone > CANCEL_RATIO * total:
            return True
        k += t.size
    return False


def _pairs(ranked: list[FamilyFit], second_only: list[FamilyFit], fams: dict[str, FamilyFit], ctx: ModelContext,
           y: np.ndarray, sigma: np.ndarray) -> list[ModelFit]:
    """Forward from the best single and from each evidence-backed family (every other family added to it), and
    every pair of the next best ones.

    A shaped family whose shape a uniform gain mimics on its own (second_only) is tried beside the best single
    too, and kept only if the pair beats the same pair with a uniform gain in its place (its signature in the
    company of the other effect)."""
    if not ranked:
        return []
    # forward from the best single and from every family its own trace evidence backs
    bases = [ranked[0], *(ff for ff in ranked[1:] if ff.evidence_z > 0)]
    seen: set[frozenset[str]] = set()
    combos = []
    for base in bases:
        for other in ranked:
            key = frozenset((base.family.name, other.family.name))
            if other is not base and key not in seen:
                seen.add(key)
                combos.append((base, other))
    for a, b in itertools.combinations(ranked[1:POOL], 2):
        key = frozenset((a.family.name, b.family.name))
        if key not in seen:
            seen.add(key)
            combos.append((a, b))
    out = [f for f in (_pair_fit(a, b, ctx, y, sigma) for a, b in combos) if f is not None]
    gain = fams["uniform_gain"]
    for shaped in second_only:
        pair = _pair_fit(ranked[0], shaped, ctx, y, sigma)
        stand_in = _pair_fit(ranked[0], gain, ctx, y, sigma)
        if pair is not None and (stand_in is None or pair.bic + SIGNATURE_MARGIN < stand_in.bic):
            out.append(pair)
    return out


def thin_data(al: Aligned, ctx: ModelContext) -> list[str]:
    """What the data lack for the tests to decide (empty when they can)."""
    needs = []
    c = al.cycles
    grip = c[c["setpoint_kpa"] > 0.5]
    reps = grip.groupby("setpoint_kpa")["peak_force_n"].count()
    if reps.empty or int(reps.min()) < 3:
        got = int(reps.min()) if not reps.empty else 0
        needs.append(f"at least 3 repeats per gripping setpoint in the recording (has {got})")
    seeds = al.curve.count[al.curve.setpoints_kpa > 0.5]
    if seeds.size == 0 or int(seeds.min()) < 2:
        needs.append(f"at least 2 simulation seeds per setpoint (has {int(seeds.min()) if seeds.size else 0})")
    if reps.size < 2:
        needs.append(f"at least 2 gripping setpoints in common (has {reps.size})")
    r = ctx.lift_speed_ratio
    if np.isfinite(r) and (r > 10.0 or r < 0.1):
        needs.append(f"lift speeds within a factor 10 of each other (recording / simulation = {r:.3g}): a force "
                     "that depends on the speed cannot be compared across that gap")
    return needs


def underpowered(al: Aligned) -> list[str]:
    """When nothing is detected: what the data would need to see a change of POWER_SHARE of the simulated grip at
    some gripping setpoint (empty when they can already)."""
    lim = detection_limit(al)
    lim = lim[np.isfinite(lim["share_of_grip"])]
    if lim.empty or float(lim["share_of_grip"].min()) <= POWER_SHARE:
        return []
    best = lim.loc[lim["share_of_grip"].idxmin()]
    more = int(np.ceil(best["repeats"] * (best["share_of_grip"] / POWER_SHARE) ** 2))
    return [f"more repeats and seeds: the smallest peak-force change the tests could see is "
            f"{best['detectable_n']:.3g} N at {best['setpoint_kpa']:g} kPa, {best['share_of_grip']:.0%} of the "
            f"simulated grip there, so even a loss of {POWER_SHARE:.0%} of the grip at any setpoint would pass "
            f"unseen; about {more} repeats and seeds per setpoint (has {int(best['repeats'])}) would see it"]


def _common_effect(best: ModelFit, rivals: list[ModelFit], ranked: list[tuple[float, ModelFit]],
                   base: float, fams: dict[str, FamilyFit]) -> tuple[float, ModelFit] | None:
    """(score, model) of the one effect that the best pair and every pair as good as it share, where that effect
    alone still improves on the simulation by BIC_MIN_GAIN; None when the ambiguity is about more than the
    second effect."""
    if len(best.families) != 2 or any(len(m.families) != 2 for m in rivals):
        return None
    shared = set(best.families).intersection(*(set(m.families) for m in rivals))
    if len(shared) != 1:
        return None
    singles = [(s, m) for s, m in ranked if tuple(m.families) == tuple(shared)]
    if not singles or base - detection_score(singles[0][1], fams) < BIC_MIN_GAIN:
        return None
    return singles[0]


def choose(al: Aligned, signals: list[Signal], ctx: ModelContext, y: np.ndarray, sigma: np.ndarray,
           sigma_real: np.ndarray) -> Choice:
    """The verdict: none, insufficient_data, unexplained or a named model of one or two effects."""
    none_fit = fit_model((), ctx, y, sigma)
    fams = fit_families(ctx, y, sigma, signals)
    censored = censored_cycles(al, signals)
    for ff in fams.values():
        if ff.excluded is None:
            ff.excluded = direction_contradicted(ff, al, censored) or saturation_contradicted(ff, al, ctx)
        ff.signature_failed = _signature_ok(ff, fams, ctx)
    detected = [s for s in signals if s.detected]
    # a family seen in several phases (a drift: the slope before contact and the force after the release) is
    # detected by their combination even where neither feature reaches the level alone
    combined = [ff for ff in fams.values() if ff.family.vocabulary and ff.evidence_z > 0.0]
    if not any(s.force_level for s in detected):
        # without a peak-force mismatch, only an effect whose own trace signature is detected can be named
        for ff in fams.values():
            if ff.excluded is None and ff.evidence_z == 0.0 and ff.family.vocabulary:
                ff.excluded = "no peak-force mismatch is detected and its trace signature is not either"
    ranked_singles = sorted(
        ((score(ff.best, fams, ctx), ff) for ff in fams.values()
         if ff.family.vocabulary and ff.excluded is None and ff.signature_failed is None and ff.best is not None),
        key=lambda t: t[0],
    )
    # a shape that a uniform gain mimics alone may still be the second effect beside another one
    second_only = [ff for ff in fams.values()
                   if ff.family.vocabulary and ff.excluded is None and ff.signature_failed and ff.best is not None]
    choice = Choice("none", None, none_fit, fams, [])
    base = none_fit.bic
    if not detected and not combined:
        needs = thin_data(al, ctx) or underpowered(al)
        if needs:
            choice.verdict = "insufficient_data"
            choice.needs = needs
            choice.reasons.append("no signal exceeds its threshold, but the data cannot support that verdict: needs "
                                  + "; ".join(needs))
        else:
            choice.reasons.append(
                f"no signal exceeds its threshold (peak force {signals[0].significance:.1f} sigma against the "
                "recording's repeat scatter; trace features within scatter)")
        choice.ranked = [(s, ff.best) for s, ff in ranked_singles if ff.best is not None]
        return choice
    singles = [ff for _, ff in ranked_singles]
    pairs = [m for m in _pairs(singles, second_only, fams, ctx, y, sigma) if not cancels(m, fams, ctx, sigma)]
    models = [ff.best for ff in singles if ff.best is not None] + pairs
    ranked = sorted(((score(m, fams, ctx), m) for m in models), key=lambda t: t[0])
    choice.ranked = ranked
    choice.scores = {m.label: s for s, m in ranked}
    if not ranked:
        choice.verdict = "unexplained"
        choice.reasons.append("no candidate can be fitted to these data")
        return choice
    best_score, best = ranked[0]
    if len(best.families) == 2:
        # the credit of a trace signal below its detection level ranks models, it does not make an effect: a
        # second effect has to improve the score with the detected evidence only, or the other effect is named alone
        made = score(best, fams, ctx, credit=False)
        alone = [(s1, m1) for s1, m1 in ranked
                 if set(m1.families) < set(best.families) and score(m1, fams, ctx, credit=False) <= made]
        if alone:
            best_score, best = min(alone, key=lambda t: t[0])
            choice.caveats.append(f"a second effect beside {best.label} is backed only by trace signals below "
                                  "their detection level: not named")
    gain = base - best_score
    choice.model = best
    ok = True
    found = base - detection_score(best, fams)
    if found < BIC_MIN_GAIN:
        ok = False
        choice.reasons.append(f"best model {best.label} improves the BIC by only {found:.1f} (< {BIC_MIN_GAIN:g}) "
                              "with its detected trace evidence")
    refs = [fams[r.name].best for r in REFERENCES if fams[r.name].best is not None]
    ref_best = min(refs, key=lambda f: f.bic) if refs else None
    if ok and ref_best is not None and ref_best.bic + BIC_AMBIGUOUS < best_score:
        ok = False
        choice.reasons.append(f"a {ref_best.families[0].replace('_', ' ')} (not an effect of the list) fits better "
                              f"than {best.label} (BIC {ref_best.bic:.1f} vs score {best_score:.1f})")
    elif ok and ref_best is not None and ref_best.bic - BIC_AMBIGUOUS < best_score:
        choice.caveats.append(f"on these data {best.label} is indistinguishable from a "
                              f"{ref_best.families[0].replace('_', ' ')} (BIC {ref_best.bic:.1f} vs score "
                              f"{best_score:.1f}): the physics named is the list's reading of that shape")
    # held-out gripping setpoints and repeats of them; the vented no-grip level always trains: it is not on the
    # vacuum curve, and its peak is the load cell's noise maximum around the residual friction, which differs
    # between the sides by a few noise sigmas whatever the physics
    sp = al.cycles["setpoint_kpa"].to_numpy(dtype=np.float64)
    gripping = sp > VENTED_KPA
    groups = [np.where(gripping, sp, np.nan), np.where(gripping, al.cycles["repeat"].to_numpy() % 3, np.nan)]
    cross_validate(none_fit, ctx, y, sigma, groups)
    if any(fams[f].family.observable == "peak_force_n" for f in best.families):
        cross_validate(best, ctx, y, sigma, groups)
        backed = any(fams[f].evidence_z > 0 for f in best.families)
        if best.cv_score >= none_fit.cv_score * (1.05 if backed else 1.0):
            ok = False
            choice.reasons.append(f"{best.label} does not predict held-out setpoints/repeats better than the "
                                  "simulation")
    # the structure left is the grip's: the vented no-grip level is not on the vacuum curve and its peak is a noise
    # maximum (as in the cross-validation); and a cycle that reads the load cell's limit is censored (the grip
    # reached the limit, by how much is not read): a saturation model is tested on the cycles the load cell measured
    keep = gripping & (~censored if "load_cell_saturation" in best.families else True)
    choice.structure_z = structure_z(al, best.prediction, best.df, sigma_real, keep)
    serial = abs(serial_z(al.cycles, y - best.prediction))
    if ok and serial >= SERIAL_Z:
        ok = False
        choice.reasons.append(f"after {best.label} consecutive cycles still deviate together ({serial:.1f} sigma, "
                              "lag 1 in run order): a disturbance that changes from cycle to cycle, not in the list")
    alternation = abs(alternation_z(al.cycles, y - best.prediction))
    if ok and alternation >= SERIAL_Z:
        ok = False
        choice.reasons.append(f"after {best.label} every other cycle in run order still holds differently "
                              f"({alternation:.1f} sigma): two bags or load cells used in turn, or a back-and-forth "
                              "in the rig, not in the list")
    # a saturating load cell flattens the top of each setpoint's spread instead: not tested there
    slip = low_tail_z(al.cycles, y, best.prediction) if "load_cell_saturation" not in best.families else 0.0
    if ok and slip >= LOW_TAIL_Z:
        ok = False
        choice.reasons.append(f"after {best.label} some cycles at each setpoint still hold far less than their "
                              f"repeats ({slip:.1f} sigma, the spread below the median against the spread above): "
                              "cycles that slip and let go early, not in the list")
    choice.trend_z = trend_z(al, y - best.prediction, sigma)
    structured = choice.structure_z >= STRUCTURE_Z or choice.trend_z >= TREND_Z
    if ok and structured and len(best.terms) == 1:
        # the lack-of-fit test overrules the BIC's preference for the fewer parameters of a law: another form of
        # the same family that leaves no structure is taken while it still scores ahead of every other family
        others = [s2 for s2, m2 in ranked if best.families[0] not in m2.families]
        for alt in sorted(fams[best.families[0]].forms, key=lambda f: f.bic):
            alt_score = score(alt, fams, ctx)
            if alt is best or (others and alt_score >= min(others)):
                continue
            alt_sz = structure_z(al, alt.prediction, alt.df, sigma_real, keep)
            alt_tz = trend_z(al, y - alt.prediction, sigma)
            if alt_sz < STRUCTURE_Z and alt_tz < TREND_Z:
                cross_validate(alt, ctx, y, sigma, groups)
                if alt.cv_score < none_fit.cv_score:
                    choice.caveats.append(f"{best.label} leaves structure ({choice.structure_z:.1f} sigma in the "
                                          f"peak force): named as {alt.label}, which leaves none")
                    best, choice.model, best_score = alt, alt, alt_score
                    gain = base - best_score
                    choice.structure_z, choice.trend_z, structured = alt_sz, alt_tz, False
                break
    confounded = order_follows_vacuum(ctx)

    def by_wear(m2: ModelFit) -> bool:
        return "wear" in set(best.families) ^ set(m2.families)

    def margin(m2: ModelFit) -> float:
        """How close a rival must come to tie: wider for a second effect that is wear against a change with
        vacuum (the pair's first effect shared) when run order follows vacuum."""
        second = len(best.families) == len(m2.families) == 2 and set(best.families) & set(m2.families)
        return BIC_CONFOUNDED if confounded and second and by_wear(m2) else BIC_AMBIGUOUS

    rivals = [(s2, m2) for s2, m2 in ranked[1:] if s2 - best_score < margin(m2)
              and not (set(m2.families) <= set(best.families) or set(best.families) <= set(m2.families))]
    if ok and rivals:
        rival_models = [m for _, m in rivals]
        common = _common_effect(best, rival_models, ranked, base, fams)
        if common is None:
            ok = False
            s2, m2 = rivals[0]
            choice.reasons.append(f"data cannot tell {best.label} from {m2.label} (delta score "
                                  f"{s2 - best_score:.1f})")
            if confounded and by_wear(m2):
                choice.needs.append(
                    f"the setpoints run in random order (run order follows vacuum here, rank correlation "
                    f"{order_rank_correlation(ctx):.2f}): wear with use and a change with vacuum look alike")
        else:
            s1, single = common
            (name,) = single.families
            seconds = sorted({f for m in (best, *rival_models) for f in m.families} - {name})
            choice.caveats.append(
                f"a second effect beside {name} is needed (score {s1 - best_score:.1f} better with one) but the "
                f"data cannot tell {' from '.join(seconds)}: the rest is left to the non-parametric discrepancy")
            best_score, best, gain = s1, single, base - s1
            choice.model = single
            choice.leaves_structure = True
            structured = False
            cross_validate(single, ctx, y, sigma, groups)
            if single.cv_score >= none_fit.cv_score:
                ok = False
                choice.reasons.append(f"{single.label} alone does not predict held-out setpoints/repeats better "
                                      "than the simulation")
    if ok and structured:
        excess = none_fit.chi2 - y.size
        share = (none_fit.chi2 - best.chi2) / excess if excess > 0 else 0.0
        where = f"{choice.structure_z:.1f} sigma in the peak force, {choice.trend_z:.1f} sigma with run order"
        if share >= EXPLAINED_SHARE and choice.structure_z < CAVEAT_Z:
            choice.caveats.append(f"{best.label} explains {share:.0%} of the mismatch but leaves structure ({where})")
            choice.leaves_structure = True
        else:
            ok = False
            choice.reasons.append(f"{best.label} explains only {share:.0%} of the mismatch and leaves structure "
                                  f"({where})")
    thin = thin_data(al, ctx)
    if ok and thin:
        choice.caveats.append("thin data: needs " + "; ".join(thin))
    if ok:
        choice.verdict = "named"
        choice.reasons.append(
            f"{best.label} improves the score by {gain:.1f} over the simulation as is (BIC {base:.1f} -> "
            f"{best.bic:.1f}, {best.df:.1f} effective parameters), CV RMSE {best.cv_rmse_n:.3g} N vs "
            f"{none_fit.cv_rmse_n:.3g} N")
    elif thin or choice.needs:
        choice.verdict = "insufficient_data"
        choice.needs = [*thin, *choice.needs]
        choice.reasons.append("a mismatch is detected but the data cannot support a diagnosis: needs "
                              + "; ".join(choice.needs))
    else:
        choice.verdict = "unexplained"
    return choice
