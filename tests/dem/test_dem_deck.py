"""DEM deck generator: wall-force magnitudes and regions, the 15 % time-step rule, bed consistency, meshes."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from jamrig.campaign.config import load_campaign, parse_campaign
from jamrig.dem.bed import plan_bed
from jamrig.dem.deck import (
    PHASE_CUBE_IN,
    PHASE_CUBE_OUT,
    PHASE_INSERT,
    PHASE_PRESSURE,
    PHASE_SETTLE,
    WALLFORCE_THICKNESS_BEADS,
    build_model,
    insertion_seed,
    mesh_texts,
    pressure_deck,
    settle_deck,
)
from jamrig.dem.mesh import bottom_triangles, cube_triangles
from jamrig.dem.run import liggghts_command
from jamrig.dem.scale import CI, PAPER
from jamrig.dem.timestep import UnstableTimestepError, check_timestep, hertz_time_s, rayleigh_time_s

ROOT = Path(__file__).resolve().parents[2]
MATTE = ROOT / "examples" / "paper-2.5mm-matte.toml"


def _eval_liggghts(expr: str, variables: dict[str, float], counts: dict[str, int]) -> float:
    """Evaluates an equal-style expression of the kind the deck writes (numbers, v_x, count(all,R), ==, <, >=)."""
    py = re.sub(r"count\(all,(\w+)\)", lambda m: str(counts[m.group(1)]), expr)
    py = re.sub(r"v_(\w+)", lambda m: repr(variables[m.group(1)]), py)
    py = re.sub(r"\$\{(\w+)\}", lambda m: repr(variables[m.group(1)]), py)
    return float(eval(py, {"__builtins__": {}}, {}))


def _variables(deck: str) -> dict[str, str]:
    return dict(re.findall(r"^variable (\w+) equal (.+)$", deck, flags=re.M))


@pytest.fixture(scope="module")
def ci_model():
    return build_model(load_campaign(MATTE), CI, seeds=3)


# ---------------------------------------------------------------------- time step


def test_rayleigh_time_of_the_papers_glass_and_its_step_passes() -> None:
    t_r = rayleigh_time_s(1.25e-3, 2230.0, 6.4e10, 0.2)
    assert t_r == pytest.approx(1.249e-6, rel=1e-3)
    check = check_timestep(1.2e-7, 1.25e-3, 2230.0, 6.4e10, 0.2, impact_speed_m_s=2.0)
    assert check.ok
    assert check.rayleigh_fraction == pytest.approx(0.096, abs=0.001)  # what fix check/timestep/gran reports
    assert check.limit_s == pytest.approx(0.15 * 1.249e-6, rel=1e-3)
    assert hertz_time_s(1.25e-3, 2230.0, 6.4e10, 0.2, 2.0) > t_r  # the Rayleigh time is the binding one here


def test_unstable_step_is_refused_with_the_numbers() -> None:
    with pytest.raises(UnstableTimestepError) as err:
        check_timestep(2.5e-7, 1.25e-3, 2230.0, 6.4e10, 0.2, impact_speed_m_s=2.0)
    msg = str(err.value)
    assert "2.5e-07 s" in msg and "20.0 % of the Rayleigh time 1.249e-06 s" in msg and "1.87e-07 s" in msg


def test_deck_generator_refuses_an_unstable_scale() -> None:
    campaign = load_campaign(MATTE)
    fast = dataclasses.replace(PAPER, timestep_s=5e-7)
    with pytest.raises(UnstableTimestepError, match="unstable DEM time step refused"):
        build_model(campaign, fast)
    assert build_model(campaign, PAPER).timestep_check.ok


def test_ci_scale_step_is_within_the_rule(ci_model) -> None:
    c = ci_model.timestep_check
    assert c.ok and 0.07 < c.rayleigh_fraction < 0.09  # 5e-6 s for r = 2 mm, E = 6.4e7 Pa


# ---------------------------------------------------------------------- bed


def test_bed_check_names_the_papers_inconsistency_and_what_each_scale_honours(ci_model) -> None:
    paper = plan_bed(1.25e-3, 2230.0, 0.310, "mass")
    assert 16_500 < paper.n_beads < 17_500  # 0.310 kg of 2.5 mm glass, "about 17,000"
    assert paper.beads_in_paper_container == pytest.approx(4700, rel=0.03)
    assert not paper.consistent
    assert paper.container_edge_m == pytest.approx(0.061, abs=0.001)  # the 6.1 cm cube
    assert paper.mass_kg == pytest.approx(0.310, rel=1e-3)
    text = " ".join(paper.report())
    assert "inconsistent by a factor 3.6" in text and "honours the mass" in text and "not the paper's 0.04 m" in text
    ci = ci_model.bed
    assert ci.n_beads == 1000 and ci.container_edge_m == 0.04 and ci.honours == "container"
    assert "the mass is 0.075 kg, not the rig's 0.310 kg" in " ".join(ci.report())
    with pytest.raises(ValueError, match=r"need .* m³"):
        plan_bed(1.25e-3, 2230.0, 0.310, "container", radius_m=2e-3, n_beads=2000, container_edge_m=0.04)


# ---------------------------------------------------------------------- wall forces


def test_wallforce_magnitude_is_pressure_times_area_over_beads_in_region(ci_model) -> None:
    deck = pressure_deck(ci_model, 40.0)
    eq = _variables(deck)
    edge, cube = ci_model.container_edge_m, ci_model.cube_edge_m
    bed_h = 0.045
    values = {"P": 40_000.0, "bedh": bed_h}
    for name, area in (("wf_xlo", edge * bed_h), ("wf_xhi", edge * bed_h), ("wf_ylo", edge * bed_h),
                       ("wf_yhi", edge * bed_h), ("wf_bot", edge**2 - cube**2)):
        for n in (1, 7, 113):
            values[f"n_{name}"] = _eval_liggghts(eq[f"n_{name}"], values, {name: n})
            f = _eval_liggghts(eq[f"f_{name}"], values, {})
            assert f == pytest.approx(40_000.0 * area / n, rel=1e-9), (name, n)
        values[f"n_{name}"] = _eval_liggghts(eq[f"n_{name}"], values, {name: 0})
        assert math.isfinite(_eval_liggghts(eq[f"f_{name}"], values, {}))  # an empty region divides by 1
    # every bead in a region is pushed toward the centre, recomputed each step through count()
    assert re.search(r"^fix wf_xlo all addforce v_f_wf_xlox 0 0 region wf_xlo$", deck, re.M)
    assert re.search(r"^fix wf_xhi all addforce v_f_wf_xhix 0 0 region wf_xhi$", deck, re.M)
    assert re.search(r"^fix wf_yhi all addforce 0 v_f_wf_yhiy 0 region wf_yhi$", deck, re.M)
    assert re.search(r"^fix wf_bot all addforce 0 0 v_f_wf_botz region wf_bot$", deck, re.M)
    assert eq["f_wf_xhix"] == "-1*v_f_wf_xhi" and eq["f_wf_xlox"] == "1*v_f_wf_xlo"
    assert eq["f_wf_botz"] == "1*v_f_wf_bot"
    # the top plate holds the same pressure on the whole container cross-section
    target = float(re.search(r"servo file plate.stl .* target_val (\S+)", deck).group(1))
    assert target == pytest.approx(-40_000.0 * edge**2)
    # the pressure is ramped over the first third of phase 5
    values["ramp"] = 0.5
    assert _eval_liggghts(eq["P"], values, {}) == pytest.approx(20_000.0)
    values["ramp"] = 2.0
    assert _eval_liggghts(eq["P"], values, {}) == pytest.approx(40_000.0)


def test_wallforce_region_geometry(ci_model) -> None:
    deck = pressure_deck(ci_model, 40.0)
    blocks = {m[0]: tuple(m[1:]) for m in re.findall(
        r"^region (wf_\w+) block (\S+) (\S+) (\S+) (\S+) (\S+) (\S+) units box$", deck, re.M)}
    assert set(blocks) == {"wf_xlo", "wf_xhi", "wf_ylo", "wf_yhi", "wf_bot", "wf_cav"}
    a = ci_model.container_edge_m / 2.0
    t = WALLFORCE_THICKNESS_BEADS * ci_model.diameter_m
    assert t == pytest.approx(0.006)
    num = {k: [float(v) if not v.startswith("$") else v for v in b] for k, b in blocks.items()}
    assert num["wf_xlo"][:2] == pytest.approx([-a, -a + t]) and num["wf_xlo"][2:4] == pytest.approx([-a, a])
    assert num["wf_xhi"][:2] == pytest.approx([a - t, a])
    assert num["wf_ylo"][2:4] == pytest.approx([-a, -a + t]) and num["wf_yhi"][2:4] == pytest.approx([a - t, a])
    for side in ("wf_xlo", "wf_xhi", "wf_ylo", "wf_yhi"):
        assert num[side][4] == 0.0 and num[side][5] == "${bedtop}"  # bottom of the bed up to its measured top
    assert num["wf_bot"][:4] == pytest.approx([-a, a, -a, a]) and num["wf_bot"][4:] == pytest.approx([0.0, t])
    h = ci_model.cube_edge_m / 2.0
    assert num["wf_cav"] == pytest.approx([-h, h, -h, h, 0.0, ci_model.insert_depth_m])
    assert deck.index("region wf_cav") > deck.index(f"variable phase equal {PHASE_CUBE_OUT}")  # only in phase 6
    assert "variable bedtop0 equal bound(all,zmax)" in deck


def test_contact_model_walls_and_meshes(ci_model) -> None:
    deck = pressure_deck(ci_model, 40.0)
    assert "pair_style gran model hertz tangential history\n" in deck
    mesh_walls = re.findall(r"^fix \w+ all wall/gran .* mesh .*$", deck, re.M)
    assert mesh_walls == ["fix walls all wall/gran model hertz tangential history mesh n_meshes 3 meshes bottom "
                          "cube plate limitForce on"]  # one mesh wall fix, limitForce last
    assert "hard_particles" not in deck
    paper = build_model(load_campaign(MATTE), PAPER, seeds=1)
    paper_deck = settle_deck(paper, 0)
    assert "units si\nhard_particles yes\n" in paper_deck and "timestep 1.2e-07" in paper_deck
    # mu from roughness; rows over beads, container, cube: the cube's friction is the container's without effects
    assert "coefficientFriction peratomtypepair 3 0.918896 0.4 0.4 0.4 0.4 0.4 0.4 0.4 0.4" in paper_deck
    assert "create_box 3 domain" in paper_deck and "cube.stl type 3" in paper_deck
    zero = pressure_deck(ci_model, 0.0)
    assert "servo" not in zero and "addforce" not in zero and "n_meshes 2 meshes bottom cube" in zero


def test_settle_deck_phases_seeds_and_restart(ci_model) -> None:
    decks = [settle_deck(ci_model, k) for k in range(3)]
    seeds = [int(re.search(r"insert/pack seed (\d+)", d).group(1)) for d in decks]
    assert len(set(seeds)) == 3 and all(s > 10000 for s in seeds)
    assert all(all(s % p for p in range(2, int(s**0.5) + 1)) for s in seeds)  # primes, as LIGGGHTS requires
    assert insertion_seed(0) == 10007
    d = decks[0]
    assert "particles_in_region 1000 region insert" in d and "write_restart settled.restart" in d
    order = [int(x) for x in re.findall(r"^variable phase equal (\d)$", d, re.M)]
    assert order == [PHASE_INSERT, PHASE_SETTLE, PHASE_CUBE_IN]  # phase 3 (conditioning) has no DEM counterpart
    s = ci_model.steps
    runs = [int(x) for x in re.findall(r"^run (\d+)$", d, re.M)]
    assert runs == [s.insert, s.settle, s.cube_in, s.hold]
    speed = float(re.search(r"move/mesh mesh cube linear 0 0 (\S+)", d).group(1))
    assert speed * s.cube_in * ci_model.timestep_s == pytest.approx(ci_model.insert_depth_m)
    p = pressure_deck(ci_model, 10.0)
    assert [int(x) for x in re.findall(r"^variable phase equal (\d)$", p, re.M)] == [PHASE_PRESSURE, PHASE_CUBE_OUT]
    assert "read_restart settled.restart" in p


def test_cube_path_and_phase_of_each_step(ci_model) -> None:
    m, s = ci_model, ci_model.steps
    assert m.cube_top_z_m(0) == 0.0 and m.phase_of_step(1) == PHASE_INSERT
    assert m.phase_of_step(s.insert + 1) == PHASE_SETTLE
    mid = s.insert + s.settle + s.cube_in // 2
    assert m.cube_top_z_m(mid) == pytest.approx(m.insert_depth_m / 2, rel=1e-3) and m.phase_of_step(mid) == 4
    assert m.cube_top_z_m(s.settle_run + s.pressure) == pytest.approx(m.insert_depth_m)
    end = s.settle_run + s.pressure_run
    assert m.cube_top_z_m(end) == pytest.approx(m.insert_depth_m - m.out_travel_m)
    assert m.cube_top_z_m(end) < 0.0 and m.phase_of_step(end) == PHASE_CUBE_OUT


def test_meshes() -> None:
    tris = cube_triangles(0.02)
    assert len(tris) == 12
    for t in tris:  # outward normals
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = t
        n = ((by - ay) * (cz - az) - (bz - az) * (cy - ay), (bz - az) * (cx - ax) - (bx - ax) * (cz - az),
             (bx - ax) * (cy - ay) - (by - ay) * (cx - ax))
        centroid = ((ax + bx + cx) / 3, (ay + by + cy) / 3, (az + bz + cz) / 3 + 0.01)
        assert sum(a * b for a, b in zip(n, centroid, strict=True)) > 0
    bottom = bottom_triangles(0.04, 0.02)
    area = sum(abs((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])) / 2 for a, b, c in bottom)
    assert area == pytest.approx(0.04**2 - 0.02**2)
    for a, b, c in bottom:  # nothing covers the hole
        cx, cy = (a[0] + b[0] + c[0]) / 3, (a[1] + b[1] + c[1]) / 3
        assert not (abs(cx) < 0.01 and abs(cy) < 0.01)
    texts = mesh_texts(build_model(parse_campaign('name = "m"\n', require_plan=False), CI))
    assert set(texts) == {"bottom.stl", "cube.stl", "plate.stl"} and texts["cube.stl"].count("facet normal") == 12


def test_liggghts_command_line() -> None:
    one = liggghts_command("in.liggghts", 1)
    assert one[0].endswith("stdbuf") and one[1] == "-o0" and one[2].endswith("liggghts")
    assert one[3:] == ["-in", "in.liggghts", "-log", "log.liggghts"]
    two = liggghts_command("in.liggghts", 2)
    assert two[0].endswith("mpirun") and two[1:4] == ["--allow-run-as-root", "-np", "2"]
    assert two[4:] == one


def test_run_dem_refuses_before_running_anything(tmp_path: Path) -> None:
    from jamrig.dem import run_dem

    campaign = tmp_path / "c.toml"
    campaign.write_text('name = "c"\n[pressures]\nsetpoints_kpa = [20]\nrepeats = 1\n')
    existing = tmp_path / "old.h5"
    existing.write_bytes(b"keep")
    with pytest.raises(FileExistsError, match=r"old\.h5 exists"):
        run_dem(campaign, existing, progress=False)
    assert existing.read_bytes() == b"keep"
    with pytest.raises(ValueError, match="unknown, choose one of ci, paper"):
        run_dem(campaign, tmp_path / "a.h5", scale="huge", progress=False)
    with pytest.raises(ValueError, match="--np 0"):
        run_dem(campaign, tmp_path / "a.h5", np=0, progress=False)
    with pytest.raises(ValueError, match="--seeds 0"):
        run_dem(campaign, tmp_path / "a.h5", seeds=0, progress=False)
    assert not (tmp_path / "a.h5").exists()
