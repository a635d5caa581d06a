"""Generate the synthetic collapse case: a linear simulation summary and a recording whose force collapses above
~40 kPa (both made by the simulated rig; see README.md)."""

from pathlib import Path

from jamrig.sim import Effects, RigParams
from jamrig.sim.effects import MembraneStretch
from jamrig.sim.synth import synthesize_campaign

HERE = Path(__file__).parent
SETPOINTS_KPA = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0]


def main() -> None:
    """Write sim_summary.csv (5 DEM-like runs per setpoint) and recording.csv (9 repeats with traces)."""
    rig = RigParams(grain_type="matte", roughness_rms_um=0.458, scatter_rel=0.25)
    sim = synthesize_campaign(rig, SETPOINTS_KPA, 5, Effects(), seed=2018, lift_speed_mm_s=2.0, traces=False)
    sim.summary.round(5).to_csv(HERE / "sim_summary.csv", index=False)
    hidden = Effects(membrane_stretch=MembraneStretch(onset_kpa=40.0, decay_kpa=6.0))
    real = synthesize_campaign(rig, SETPOINTS_KPA, 9, hidden, seed=2019, lift_speed_mm_s=1.0, sample_rate_hz=10.0)
    assert real.traces is not None
    real.traces.round(5).to_csv(HERE / "recording.csv", index=False)


if __name__ == "__main__":
    main()
