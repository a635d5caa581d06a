"""Generated code and golden vectors are up to date with messages.toml; the schema hash tracks the schema."""

from __future__ import annotations

import dataclasses
import importlib.util
import re
import subprocess
import sys

import pytest
from conftest import ROOT

from jamrig.protocol import messages as m

SCHEMA_TOML = ROOT / "protocol" / "messages.toml"


def load_schema_module():
    spec = importlib.util.spec_from_file_location("jamrig_protocol_schema", ROOT / "protocol" / "schema.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is built
    spec.loader.exec_module(module)
    return module


def run(script: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "protocol" / script), "--check"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_generated_files_are_fresh() -> None:
    r = run("generate.py")
    assert r.returncode == 0, r.stdout + r.stderr


def test_golden_vectors_are_fresh() -> None:
    r = run("make_vectors.py")
    assert r.returncode == 0, r.stdout + r.stderr


def test_hash_in_both_languages_matches_the_schema() -> None:
    schema = load_schema_module()
    h = schema.schema_hash(SCHEMA_TOML.read_text())
    assert h == m.SCHEMA_HASH
    header = (ROOT / "firmware" / "src" / "protocol" / "messages_gen.h").read_text()
    found = re.search(r"kSchemaHash = 0x([0-9A-F]{8})UL", header)
    assert found is not None and int(found.group(1), 16) == h


def test_modified_schema_changes_the_hash(tmp_path) -> None:
    schema = load_schema_module()
    text = SCHEMA_TOML.read_text()
    base = schema.schema_hash(text)
    edits = [
        text.replace('array = "Sample", max = 6 }', 'array = "Sample", max = 5 }'),
        text.replace('name = "ACK"\nid = 0x80', 'name = "ACK"\nid = 0x85'),
        text.replace('{ name = "t_us", type = "u32", unit = "s"', '{ name = "t_us", type = "i32", unit = "s"', 1),
        text.replace("version = 1\n", "version = 2\n", 1),
    ]
    for edited in edits:
        assert edited != text, "edit did not apply; update the test to the schema"
        assert schema.schema_hash(edited) != base
    # the hash is over the parsed content: comments and layout do not change it
    assert schema.schema_hash("# a comment\n" + text.replace("\n[[message]]\n", "\n\n[[message]]  # x\n")) == base
    # and a modified copy still loads and reports its own hash
    copy = tmp_path / "messages.toml"
    copy.write_text(edits[3])
    assert schema.load(copy).hash32 == schema.schema_hash(edits[3]) != base


def test_the_device_contract_refuses_an_inconsistent_schema(tmp_path) -> None:
    """A frame size, a gate or a default that would drift between layers fails at load (so at generate --check)."""
    schema = load_schema_module()
    text = SCHEMA_TOML.read_text()
    broken = {
        "samples_per_frame": text.replace('array = "Sample", max = 6 }', 'array = "Sample", max = 5 }'),
        "allowed": text.replace('name = "HOME"\nid = 0x04\ndirection = "host_to_device"\nreply = "ACK"\nallowed = []\n',
                                'name = "HOME"\nid = 0x04\ndirection = "host_to_device"\nreply = "ACK"\n'),
        "default": text.replace('type = "u8", default = 80,', 'type = "u8", default = 8,'),
        "sample_ring": text.replace("sample_ring = { value = 13,", "sample_ring = { value = 200,"),
    }
    for what, edited in broken.items():
        assert edited != text, f"{what}: edit did not apply; update the test to the schema"
        copy = tmp_path / f"{what}.toml"
        copy.write_text(edited)
        with pytest.raises(schema.SchemaError):
            schema.load(copy)


def test_generated_contract_matches_the_schema() -> None:
    """The Python contract is the schema's: defaults, gates and limits (the C++ header comes from the same
    generator and the native tests build against it)."""
    from jamrig.protocol import contract
    from jamrig.protocol import messages as m

    s = load_schema_module().load()
    cfg = {f.name: f.default for f in s.structs["DeviceConfig"].fields}
    assert dataclasses.asdict(contract.DEFAULT_CONFIG) == cfg
    by_id = {c.id: c for c in s.commands}
    assert {i for i, c in by_id.items() if "faulted" in c.allowed} == contract.WHEN_FAULTED
    assert {i for i, c in by_id.items() if "busy" not in c.allowed} == contract.NEED_IDLE
    assert {lim.name: lim.value for lim in s.device} == dataclasses.asdict(contract.DEVICE)
    assert tuple(p for p in m.Phase if p != m.Phase.IDLE) == contract.CYCLE_PHASES
    assert contract.DEVICE.samples_per_frame == m.Samples.MAX_ITEMS
