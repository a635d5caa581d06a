"""One phase palette for every view: the live plots (pyqtgraph) and the report figures (matplotlib) shade the
phases with these colours and name them with the schema's labels (`jamrig.protocol.contract.PHASE_LABELS`)."""

from __future__ import annotations

from jamrig.protocol import messages as m
from jamrig.protocol.contract import PHASE_LABELS

# (r, g, b) per phase; shading uses them with a low alpha, legends at full strength
PHASE_COLORS: dict[int, tuple[int, int, int]] = {
    m.Phase.HOME: (140, 140, 140),
    m.Phase.TARE: (70, 150, 220),
    m.Phase.CONDITION: (160, 100, 200),
    m.Phase.APPROACH: (240, 150, 40),
    m.Phase.JAM: (60, 170, 90),
    m.Phase.LIFT: (220, 70, 70),
}
assert set(PHASE_COLORS) == set(PHASE_LABELS), "a phase without a colour: add it to PHASE_COLORS"


def phase_rgb01(phase: int) -> tuple[float, float, float]:
    """The phase's colour for matplotlib."""
    r, g, b = PHASE_COLORS.get(int(phase), (200, 200, 200))
    return (r / 255.0, g / 255.0, b / 255.0)


def phase_label(phase: int) -> str:
    """`4 approach`: the number and the schema's name, everywhere a phase is shown."""
    return PHASE_LABELS.get(int(phase), f"phase {phase}")


def phase_labels(backend: str = "") -> dict[int, str]:
    """The phases' names for a recording of `backend`: a DEM run's own (insert, settle, ...), else the rig's."""
    if backend == "dem":
        from jamrig.dem.deck import PHASE_LABELS as DEM_PHASE_LABELS

        return DEM_PHASE_LABELS
    return dict(PHASE_LABELS)

