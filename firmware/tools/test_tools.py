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


def test_missing_hex_suggests_building_it(tmp_path):
    with pytest.raises(firmware_flash.FlashError, match="jamrig firmware build"):
        firmware_flash.flash("/dev/ttyACM0", tmp_path / "none.hex")


def test_missing_avrdude_says_so(tmp_path):
    hex_file = tmp_path / "fw.hex"
    hex_file.write_text(":00000001FF\n")
    with pytest.raises(firmware_flash.FlashError, match="not installed: sudo apt-get install avrdude"):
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


def _problems_with(monkeypatch, old, new):
    text = (check_sources.FW / "platformio.ini").read_text()
    assert old in text
    cp = check_sources.configparser.ConfigParser(inline_comment_prefixes=(";",), comment_prefixes=(";", "#"))
    cp.read_string(text.replace(old, new, 1))
    monkeypatch.setattr(check_sources, "read_ini", lambda: cp)
    return check_sources.problems(None)


def test_both_bauds_build_the_offline_flags():
    make_flags = ["-DJAMRIG_BAUD=115200UL", *check_sources.build_flags(check_sources.read_ini(), "uno")[1:]]
    assert check_sources.problems(make_flags) == []
    cp = check_sources.read_ini()
    assert check_sources.build_flags(cp, "uno_1mbaud")[0] == "-DJAMRIG_BAUD=1000000UL"
    assert check_sources.src_filter(cp, "uno_1mbaud") == check_sources.sources_txt()  # through `extends`


def test_what_pio_builds_differently_is_reported(monkeypatch):
    found = _problems_with(monkeypatch, "platform_packages = platformio/toolchain-atmelavr@~1.50400.0", "")
    assert any("must pin" in p for p in found)
    found = _problems_with(monkeypatch, "  -fpermissive\n", "")
    assert any("-fpermissive" in p for p in found)
    found = _problems_with(monkeypatch, "  -std=gnu++17\n  -Wall", "  -std=gnu++14\n  -Wall")
    assert any("C++17" in p for p in found)


def test_the_pinned_toolchain_is_the_offline_compiler():
    import subprocess

    version = subprocess.run(["avr-gcc", "-dumpversion"], capture_output=True, text=True, check=True).stdout.strip()
    assert version == check_sources.DEBIAN_AVR_GCC
