#!/usr/bin/env python3
"""Checks that platformio.ini builds what the offline build builds, and that its native test env can build.

The uno envs (one per baud rate) compile sources.txt with firmware.mk's flags, unflag what PlatformIO's bare
atmelavr builder adds, and pin the avr-gcc release Debian's gcc-avr is; the native env compiles the portable
sources and the same test files as test/CMakeLists.txt, as C++17 (googletest 1.17), with a main() of its own.
"""

from __future__ import annotations

import argparse
import configparser
import re
import sys
from pathlib import Path

FW = Path(__file__).resolve().parent.parent


def sources_txt(path: Path = FW / "sources.txt") -> list[str]:
    """The source list: every non-blank line that is not a comment."""
    out = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            out.append(line)
    return out


def read_ini(path: Path = FW / "platformio.ini") -> configparser.ConfigParser:
    cp = configparser.ConfigParser(inline_comment_prefixes=(";",), comment_prefixes=(";", "#"))
    cp.read_string(path.read_text())
    return cp


BAUDS = {"uno": 115200, "uno_1mbaud": 1000000}
PIO_BUILDER_ADDS = ["-fpermissive", "-Wno-error=narrowing", "-fuse-linker-plugin"]
TOOLCHAIN = "platformio/toolchain-atmelavr@~1.50400.0"  # avr-gcc 5.4.0
DEBIAN_AVR_GCC = "5.4.0"


def option(cp: configparser.ConfigParser, section: str, name: str) -> str:
    """An option as PlatformIO reads it: inherited through `extends`, `${section.option}` substituted."""
    while not cp.has_option(section, name):
        if not cp.has_option(section, "extends"):
            raise KeyError(f"[{section}] has no {name}")
        section = cp.get(section, "extends").strip()
    text = cp.get(section, name)
    return re.sub(r"\$\{([^.}]+)\.([^}]+)\}", lambda mo: option(cp, mo.group(1), mo.group(2)), text)


def src_filter(cp: configparser.ConfigParser, env: str) -> list[str]:
    """The files a build_src_filter of the form `-<*> +<file> ...` selects."""
    text = option(cp, f"env:{env}", "build_src_filter")
    items = re.findall(r"([+-])<([^>]*)>", text)
    if not items or items[0] != ("-", "*"):
        raise ValueError(f"[env:{env}] build_src_filter must start with -<*>")
    return [path for sign, path in items[1:] if sign == "+"]


def build_flags(cp: configparser.ConfigParser, env: str) -> list[str]:
    return option(cp, f"env:{env}", "build_flags").split()


def build_unflags(cp: configparser.ConfigParser, env: str) -> list[str]:
    try:
        return option(cp, f"env:{env}", "build_unflags").split()
    except KeyError:
        return []


def native_problems(cp: configparser.ConfigParser) -> list[str]:
    found = []
    flags, unflags = build_flags(cp, "native"), build_unflags(cp, "native")
    if "-std=gnu++17" not in flags and "-std=c++17" not in flags:
        found.append(f"[env:native] build_flags {flags} lack -std=gnu++17 (googletest 1.17 needs C++17)")
    if not {"-std=gnu++11", "-std=gnu++14"} <= set(unflags):
        found.append(f"[env:native] build_unflags {unflags} must remove -std=gnu++11 and -std=gnu++14")
    tests = sorted(p.name for p in (FW / "test").glob("*.cpp"))
    mains = [t for t in tests if re.search(r"^int main\(", (FW / "test" / t).read_text(), re.M)]
    if len(mains) != 1:
        found.append(f"the native tests need exactly one main() (PlatformIO links no gtest_main), found in {mains}")
    cmake = (FW / "test" / "CMakeLists.txt").read_text()
    exe = re.search(r"add_executable\(firmware_tests ([^)]*)\)", cmake)
    listed = sorted(exe.group(1).split()) if exe else []
    if listed != tests:
        found.append(f"test/CMakeLists.txt builds {listed}, PlatformIO builds every test/*.cpp {tests}")
    if "gtest_main" in cmake:
        found.append("test/CMakeLists.txt links gtest_main: test_main.cpp is the main() of both builds")
    if not re.search(r"CMAKE_CXX_STANDARD 17", cmake):
        found.append("test/CMakeLists.txt must build C++17, as [env:native] does")
    return found


def uno_problems(cp: configparser.ConfigParser, make_flags: list[str] | None) -> list[str]:
    found = []
    envs = [sec.split(":", 1)[1] for sec in cp.sections() if sec.startswith("env:") and sec != "env:native"]
    if sorted(envs) != sorted(BAUDS):
        found.append(f"platformio.ini has the board envs {envs}, expected one per baud rate {sorted(BAUDS)}")
    for env in envs:
        if env not in BAUDS:
            continue
        if src_filter(cp, env) != sources_txt():
            found.append(f"[env:{env}] build_src_filter differs from sources.txt")
        if make_flags is not None:
            want = [f"-DJAMRIG_BAUD={BAUDS[env]}UL" if f.startswith("-DJAMRIG_BAUD=") else f for f in make_flags]
            if build_flags(cp, env) != want:
                found.append(f"[env:{env}] build_flags {build_flags(cp, env)} differ from firmware.mk's {want}")
        missing = [f for f in PIO_BUILDER_ADDS if f not in build_unflags(cp, env)]
        if missing:
            found.append(f"[env:{env}] build_unflags must remove {missing}, which PlatformIO's builder adds and "
                         "the offline build does not use")
        try:
            pinned = option(cp, f"env:{env}", "platform_packages").strip()
        except KeyError:
            pinned = ""
        if pinned != TOOLCHAIN:
            found.append(f"[env:{env}] must pin {TOOLCHAIN} (avr-gcc {DEBIAN_AVR_GCC}, Debian's gcc-avr)")
    return found


def problems(make_flags: list[str] | None) -> list[str]:
    found = []
    srcs = sources_txt()
    for s in srcs:
        if not (FW / s).is_file():
            found.append(f"sources.txt names {s}, which does not exist")
    cp = read_ini()
    portable = [s for s in srcs if s.startswith(("src/core/", "src/protocol/"))]
    native = src_filter(cp, "native")
    if native != portable:
        found.append(f"[env:native] build_src_filter {native} differs from the portable sources {portable}")
    on_disk = sorted(str(p.relative_to(FW)) for p in (FW / "src").rglob("*.cpp"))
    missing = sorted(set(on_disk) - set(srcs))
    if missing:
        found.append(f"sources.txt leaves out {missing}")
    return found + uno_problems(cp, make_flags) + native_problems(cp)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--flags", help="firmware.mk's FW_PROJECT_FLAGS, to compare with [env:uno] build_flags")
    args = ap.parse_args()
    found = problems(args.flags.split() if args.flags is not None else None)
    for p in found:
        print(f"check_sources: {p}", file=sys.stderr)
    if not found:
        print(f"check_sources: platformio.ini and firmware.mk build the same {len(sources_txt())} sources")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
