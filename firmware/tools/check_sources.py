#!/usr/bin/env python3
"""Checks that platformio.ini builds the same sources (and uno flags) as sources.txt and firmware.mk."""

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


def src_filter(cp: configparser.ConfigParser, env: str) -> list[str]:
    """The files a build_src_filter of the form `-<*> +<file> ...` selects."""
    text = cp.get(f"env:{env}", "build_src_filter")
    items = re.findall(r"([+-])<([^>]*)>", text)
    if not items or items[0] != ("-", "*"):
        raise ValueError(f"[env:{env}] build_src_filter must start with -<*>")
    return [path for sign, path in items[1:] if sign == "+"]


def build_flags(cp: configparser.ConfigParser, env: str) -> list[str]:
    return cp.get(f"env:{env}", "build_flags").split()


def problems(make_flags: list[str] | None) -> list[str]:
    found = []
    srcs = sources_txt()
    for s in srcs:
        if not (FW / s).is_file():
            found.append(f"sources.txt names {s}, which does not exist")
    cp = read_ini()
    uno = src_filter(cp, "uno")
    if uno != srcs:
        found.append(f"[env:uno] build_src_filter {uno} differs from sources.txt {srcs}")
    portable = [s for s in srcs if s.startswith(("src/core/", "src/protocol/"))]
    native = src_filter(cp, "native")
    if native != portable:
        found.append(f"[env:native] build_src_filter {native} differs from the portable sources {portable}")
    on_disk = sorted(str(p.relative_to(FW)) for p in (FW / "src").rglob("*.cpp"))
    missing = sorted(set(on_disk) - set(srcs))
    if missing:
        found.append(f"sources.txt leaves out {missing}")
    if make_flags is not None and build_flags(cp, "uno") != make_flags:
        found.append(f"[env:uno] build_flags {build_flags(cp, 'uno')} differ from firmware.mk's {make_flags}")
    return found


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
