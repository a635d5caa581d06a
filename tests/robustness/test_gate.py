"""Commands from a host that never said HELLO, or said it with another schema's hash: random payloads of the
right size for every motion, vacuum and configuration command, against the simulated device and the firmware
in simavr. None is executed, the rig stays in the safe state, and a matching HELLO opens the gate."""

from __future__ import annotations

import random
from collections.abc import Iterator

import pytest
from cobs import cobs

from jamrig.link.probe import Probe
from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.protocol.frame import crc16
from jamrig.sim import RigParams, SimDevice

GATED = sorted(contract.NEED_HELLO)
SAFE = m.Flag.VENT_OPEN


@pytest.fixture(params=["sim", "hil"])
def probe(request: pytest.FixtureRequest) -> Iterator[Probe]:
    rig = RigParams(contact_depth_mm=3.0, start_position_mm=2.0)
    if request.param == "sim":
        dev = SimDevice(rig, seed=1)
    else:
        from jamrig.hil import HilDevice, ensure_built

        dev = HilDevice(rig, seed=1, built=ensure_built())
    p = Probe(dev.start(), heartbeat_s=0.1)
    yield p
    p.close()
    dev.stop()


def payload_size(msg_id: int) -> int:
    return len(m.MESSAGES[msg_id]().pack_payload())  # every gated command has a fixed size


def frame(msg_id: int, seq: int, payload: bytes) -> bytes:
    """Any payload framed as a valid command (right CRC and COBS), whatever its fields mean."""
    raw = bytes((m.PROTOCOL_VERSION, msg_id, seq & 0xFF)) + payload
    return cobs.encode(raw + crc16(raw).to_bytes(2, "little")) + b"\0"


def test_nothing_moves_or_pumps_without_a_matching_hello(probe: Probe) -> None:
    rng = random.Random(11)
    before = probe.status()

    def storm(label: str) -> None:
        for _ in range(4):
            for msg_id in GATED:
                n = payload_size(msg_id)
                seq = probe.next_seq()
                probe.send_raw(frame(msg_id, seq, bytes(rng.randrange(256) for _ in range(n))))
                reply = probe.reply_to(seq, 5.0)
                assert isinstance(reply, m.Nak) and reply.error == m.NakCode.NO_HELLO, (label, msg_id, reply)
        probe.pump(0.3)
        st = probe.status()
        assert st.state == m.State.IDLE and st.flags & SAFE, (label, st)
        assert not st.flags & (m.Flag.PUMP_ON | m.Flag.VALVE_OPEN | m.Flag.MOVING), (label, st)

    storm("no HELLO")
    probe.request(m.Hello(schema_hash=m.SCHEMA_HASH ^ 0x00000100))  # one bit away from ours
    storm("another schema's HELLO")
    after = probe.status()
    # executed since `before`: the two storms' STATUS, the HELLO and this STATUS; no gated command
    assert after.commands_executed - before.commands_executed == 4
    assert isinstance(probe.request(m.Hello(schema_hash=m.SCHEMA_HASH)), m.Info)
    probe.ack(m.SetVacuum(target_pa=10000))
    probe.pump(0.3)
    assert probe.status().flags & m.Flag.PUMP_ON or probe.status().vacuum_pa > 2000
    probe.ack(m.Bye())
    assert probe.status().flags & SAFE
