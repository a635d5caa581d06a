"""One blind reconcile case as the accuracy bench sees it: the two campaigns and the hidden truth."""

from __future__ import annotations

from dataclasses import dataclass, field

from jamrig_analysis.io import CampaignData


@dataclass
class Case:
    """A simulation/recording pair with its hidden truth (never shown to reconcile).

    kind: none | single | pair | oov. truth: the hidden effects' names (vocabulary names, or oov:<kind>).
    strength: the effects' signal, sum of delta chi-square (force + trace observables) as the generator measured
    it (nan when the generator does not know it). shape: a label of the campaign shape.
    """

    index: int
    kind: str
    truth: list[str]
    forms: list[str]
    strength: float
    shape: str
    detail: str
    sim: CampaignData
    real: CampaignData
    params: dict[str, float] = field(default_factory=dict)
    strengths: list[float] = field(default_factory=list)  # each effect's own delta chi-square
    # with two effects: the delta chi-square each adds beside the other (nan otherwise or where unknown)
    added_strengths: list[float] = field(default_factory=list)
