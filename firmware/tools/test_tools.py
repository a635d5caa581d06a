"""Tests of the firmware tooling: the avrdude command line, flash errors, the source-list check."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import check_sources

from jamrig import firmware_flash


def test_avrdude_arguments_for_an_uno():
    args = firmware_flash.avrdude_args("/dev/ttyACM0", Path("/x/fw.hex"), "/usr/bin/avrdude")
    assert args == [
        "/usr/bin/avrdude",
        "-c",
        "arduino",
        "-p",
        "m328p",
        "-b",
        "115200",
        "-P",
        "/dev/ttyACM0",
        "-D",
        "-U",
        "flash:w:/x/fw.hex:i",
    ]


def test_missing_hex_suggests_make_firmware(tmp_path):
    with pytest.raises(firmware_flash.FlashError, match="make firmware"):
        firmware_flash.flash("/dev/ttyACM0", tmp_path / "none.hex")


def test_missing_avrdude_says_so(tmp_path):
    hex_file = tmp_path / "fw.hex"
    hex_file.write_text(":00000001FF\n")
    with pytest.raises(firmware_flash.FlashError, match="not found on PATH"):
        firmware_flash.flash("/dev/ttyACM0", hex_file, avrdude="no-such-avrdude-here")


def test_empty_port_is_refused():
    with pytest.raises(firmware_flash.FlashError, match="port"):
        firmware_flash.avrdude_args("", Path("fw.hex"))


def test_platformio_lists_the_same_sources_as_sources_txt():
    cp = check_sources.read_ini()
    assert check_sources.src_filter(cp, "uno") == check_sources.sources_txt()
    assert check_sources.problems(None) == []


def test_a_diverging_filter_is_reported(monkeypatch):
    text = (check_sources.FW / "platformio.ini").read_text().replace("  +<src/core/cycle.cpp>\n", "", 1)
    cp = check_sources.configparser.ConfigParser(inline_comment_prefixes=(";",), comment_prefixes=(";", "#"))
    cp.read_string(text)
    monkeypatch.setattr(check_sources, "read_ini", lambda: cp)
    found = check_sources.problems(None)
    assert any("[env:uno] build_src_filter" in p for p in found)


def test_flag_mismatch_is_reported():
    found = check_sources.problems(["-DJAMRIG_BAUD=9600UL"])
    assert any("build_flags" in p for p in found)
