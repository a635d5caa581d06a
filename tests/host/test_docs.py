"""`make docs`: the API reference scripts are written against is built, covers its modules, and every public
method of the scripted API says what it does."""

from __future__ import annotations

import inspect
import re
import subprocess
from pathlib import Path

from jamrig.campaign.session import Session
from jamrig.rigs.base import Rig

ROOT = Path(__file__).resolve().parents[2]


def test_make_docs_builds_a_page_per_module(tmp_path: Path) -> None:
    proc = subprocess.run(["make", "-s", "docs", f"BUILD={tmp_path}"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    modules = re.search(r"DOC_MODULES := (.*?)\ndocs:", (ROOT / "Makefile").read_text(), re.S).group(1)
    for name in modules.replace("\\", " ").split():
        page = tmp_path / "docs" / (name.replace(".", "/") + ".html")
        assert page.is_file(), name
    session = (tmp_path / "docs" / "jamrig" / "campaign" / "session.html").read_text()
    assert "open_recording" in session and "resume=True" in session


def test_the_scripted_api_is_documented() -> None:
    for cls in (Session, Rig):
        for name, member in inspect.getmembers(cls, inspect.isfunction):
            if not name.startswith("_"):
                assert inspect.getdoc(member), f"{cls.__name__}.{name} has no docstring"
