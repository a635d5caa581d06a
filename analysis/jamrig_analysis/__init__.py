"""jamrig_analysis: peak extraction, loading, statistics, figures and sim/real reconciliation."""

from jamrig_analysis.peaks import PeakResult, estimate_noise_n, extract_peak

__all__ = ["PeakResult", "estimate_noise_n", "extract_peak"]
