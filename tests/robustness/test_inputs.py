"""Malformed campaigns, analysis inputs and hostile HDF5 files through the command line: a clear error naming
the file (exit 1 or 2), never a traceback, and nothing read from outside the file."""

from __future__ import annotations

import random
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from jamrig.cli import main as jamrig

REPO = Path(__file__).resolve().parents[2]
SMOKE = (REPO / "examples" / "smoke.toml").read_text()


def mutations(text: str, n: int, seed: int) -> list[bytes]:
    """Damaged copies of a file: bytes flipped, lines dropped or repeated, cut short, values swapped."""
    rng = random.Random(seed)
    data = text.encode()
    lines = text.splitlines(keepends=True)
    out = []
    for k in range(n):
        kind = k % 6
        if kind == 0:
            b = bytearray(data)
            for _ in range(rng.randint(1, 8)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            out.append(bytes(b))
        elif kind == 1:
            out.append(data[: rng.randrange(len(data))])
        elif kind == 2:
            ls = lines[:]
            del ls[rng.randrange(len(ls))]
            out.append("".join(ls).encode())
        elif kind == 3:
            ls = lines[:]
            i = rng.randrange(len(ls))
            ls.insert(i, ls[i])
            out.append("".join(ls).encode())
        elif kind == 4:
            words = ["1e308", "-1", "0", "nan", '"x"', "[]", "{}", "true", "99999999999999999999", "-0.0"]
            ls = [ln if "=" not in ln or rng.random() > 0.3 else ln.split("=")[0] + "= " + rng.choice(words) + "\n"
                  for ln in lines]
            out.append("".join(ls).encode())
        else:
            out.append(bytes(rng.randrange(256) for _ in range(rng.randint(0, 300))))
    return out


def runs_cleanly(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        code = jamrig(args)
    except SystemExit as exc:  # argparse
        code = int(exc.code or 0)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


def test_damaged_campaigns_are_refused_by_name_or_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    refused = 0
    for i, blob in enumerate(mutations(SMOKE, 60, seed=3)):
        p = tmp_path / f"c{i}.toml"
        p.write_bytes(blob)
        from jamrig.campaign import CampaignError, load_campaign

        try:
            load_campaign(p)
        except CampaignError as exc:
            refused += 1
            assert str(p) in str(exc) and exc.errors, exc
    assert refused >= 30  # most damage is caught; what passes is a valid campaign


def test_damaged_analysis_inputs_give_an_error_naming_the_file(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(4)
    t = np.arange(400) / 50.0
    rows = ["setpoint_kpa,repeat,t_s,position_mm,pressure_kpa,force_n,phase"]
    for sp in (0.0, 20.0, 40.0):
        for rep in (1, 2, 3):
            for k, tt in enumerate(t):
                ph = 1 + min(5, k * 6 // len(t))
                rows.append(f"{sp},{rep},{tt:.3f},{k * 0.01:.3f},{sp + rng.normal(0, 0.1):.3f},"
                            f"{max(0.0, (k - 330) * 0.1) + rng.normal(0, 0.01):.4f},{ph}")
    good = "\n".join(rows) + "\n"
    for i, blob in enumerate(mutations(good, 36, seed=5)):
        p = tmp_path / f"in{i}.csv"
        p.write_bytes(blob)
        code, err = runs_cleanly(["analyze", str(p), "--out", str(tmp_path / f"a{i}")], capsys)
        if code != 0:
            assert code == 1 and str(p) in err, err


def hostile_files(tmp_path: Path, secret: Path) -> dict[str, Path]:
    from jamrig.campaign import parse_campaign
    from jamrig.campaign.runner import run_campaign

    good = tmp_path / "good.h5"
    run_campaign(parse_campaign(SMOKE.replace("repeats = 2", "repeats = 1")), good, backend="sim", seed=1)
    out: dict[str, Path] = {}

    def variant(name: str, change) -> None:
        p = tmp_path / f"{name}.h5"
        p.write_bytes(good.read_bytes())
        with h5py.File(p, "r+") as f:
            change(f)
        out[name] = p

    def external_storage(f: h5py.File) -> None:
        g = f["cycles/0001"]
        n = len(g["force_n"])
        del g["force_n"]
        g.create_dataset("force_n", shape=(n,), dtype="f8", external=[(str(secret), 0, 8 * n)])

    def virtual(f: h5py.File) -> None:
        g = f["cycles/0001"]
        n = len(g["force_n"])
        layout = h5py.VirtualLayout(shape=(n,), dtype="f8")
        layout[:] = h5py.VirtualSource(str(secret), "x", shape=(n,))
        del g["force_n"]
        g.create_virtual_dataset("force_n", layout)

    variant("external_storage", external_storage)
    variant("external_link", lambda f: f.__setitem__("cycles/0003", h5py.ExternalLink(str(secret), "/")))
    variant("virtual", virtual)
    variant("soft_link", lambda f: f.__setitem__("cycles/0003", h5py.SoftLink("/cycles/0001")))
    variant("attr_types", lambda f: f["cycles/0001"].attrs.__setitem__("setpoint_kpa", np.arange(3)))
    variant("no_cycles", lambda f: f.__delitem__("cycles"))
    variant("ragged", lambda f: (f["cycles/0001"].__delitem__("t_s"),
                                 f["cycles/0001"].create_dataset("t_s", data=np.arange(3.0))))
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    out["truncated"] = truncated
    signature_only = tmp_path / "signature.h5"
    signature_only.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(500))
    out["signature_only"] = signature_only
    return out


def test_hostile_hdf5_files_are_refused_and_nothing_leaks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    secret = tmp_path / "secret.bin"
    marker = 123456.789
    secret.write_bytes(np.full(10000, marker).tobytes())
    for name, p in hostile_files(tmp_path, secret).items():
        for args in (["export", str(p), "--all", "--csv", str(tmp_path / f"{name}.csv")],
                     ["analyze", str(p), "--out", str(tmp_path / f"an-{name}")]):
            code, err = runs_cleanly(args, capsys)
            assert code == 1, (name, args[0], err)
            assert str(p) in err, (name, err)
        exported = tmp_path / f"{name}.csv"
        assert not exported.exists() or "123456.789" not in exported.read_text()


def test_a_symlink_planted_at_the_temporary_is_refused_and_its_target_kept(tmp_path: Path) -> None:
    victim = tmp_path / "notes.txt"
    victim.write_text("a week of lab notes")
    out = tmp_path / "run.h5"
    (tmp_path / "run.h5.tmp").symlink_to(victim)
    r = subprocess.run([sys.executable, "-m", "jamrig", "run", str(REPO / "examples" / "smoke.toml"), "--backend",
                        "sim", "--out", str(out)], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert r.returncode == 1, r.stderr
    assert "run.h5.tmp is a symbolic link: refusing to write through it" in r.stderr
    assert "Traceback" not in r.stderr
    assert victim.read_text() == "a week of lab notes"
