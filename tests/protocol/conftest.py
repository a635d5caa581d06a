"""Golden vectors for the protocol tests: `valid_vector` / `invalid_vector` parametrize over every vector."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VECTORS = ROOT / "protocol" / "vectors"


def load(name: str) -> list[dict]:
    return json.loads((VECTORS / name).read_text())


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    for arg, file in (("valid_vector", "valid.json"), ("invalid_vector", "invalid.json")):
        if arg in metafunc.fixturenames:
            vectors = load(file)
            metafunc.parametrize(arg, vectors, ids=[v["name"] for v in vectors])
