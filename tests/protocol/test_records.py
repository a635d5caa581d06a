"""A SAMPLES frame's records: counted from their bytes, unpacked once on first read, equal to the tuple they encode."""

from __future__ import annotations

import operator
import pickle

import pytest

from jamrig.protocol import decode_frame, encode_frame
from jamrig.protocol import messages as m
from jamrig.protocol.records import Records

SAMPLES = tuple(m.Sample(t_us=1000 * k, position_steps=-k, vacuum_pa=40_000 + k, load_counts=7 - k, phase=6,
                         flags=k) for k in range(5))


def decoded() -> m.Samples:
    msg = decode_frame(encode_frame(m.Samples(first_counter=9, dropped_total=2, samples=SAMPLES), 3)).message
    assert isinstance(msg, m.Samples)
    return msg


def test_decoded_records_equal_the_samples_sent() -> None:
    got = decoded()
    assert isinstance(got.samples, Records)
    assert len(got.samples) == 5
    assert got.samples == SAMPLES and operator.eq(SAMPLES, got.samples)  # both ways round
    assert got == m.Samples(first_counter=9, dropped_total=2, samples=SAMPLES)
    assert got.samples[1] == SAMPLES[1] and got.samples[-1].flags == 4 and got.samples[1:3] == SAMPLES[1:3]
    assert [s.t_us for s in got.samples] == [0, 1000, 2000, 3000, 4000]
    assert hash(got) == hash(decoded())


def test_a_changed_sample_is_unequal() -> None:
    changed = (*SAMPLES[:4], m.Sample(t_us=4000, position_steps=-4, vacuum_pa=40_004, load_counts=3, phase=6, flags=5))
    assert decoded().samples != changed
    assert decoded().samples != SAMPLES[:4]


def test_records_are_unpacked_once_and_keep_their_wire_bytes() -> None:
    records = decoded().samples
    assert isinstance(records, Records)
    assert records.raw == b"".join(s.pack() for s in SAMPLES)
    first = records[0]
    assert records[0] is first  # unpacked on the first read, kept after it


def test_records_survive_pickling() -> None:
    msg = decoded()
    again = pickle.loads(pickle.dumps(msg))
    assert again == msg and again.samples == SAMPLES


def test_a_partial_record_is_refused() -> None:
    with pytest.raises(ValueError, match="whole number of Sample"):
        Records(m.Sample, b"\x00" * (m.Sample.SIZE + 1))
