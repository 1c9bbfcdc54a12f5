"""The design calculator against the paper's Table I and Section II numbers."""

import json
import math
import subprocess
import sys

import pytest

from twin.design import load_design, mechanics
from twin.design.report import design_report, format_report

TWIN = [sys.executable, "-m", "twin.cli"]


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def test_table_one_design_matches_paper_within_one_percent() -> None:
    m = mechanics(load_design("long"))
    assert rel(m.sigma_max, 48.3e6) < 0.01  # Eq. 3
    assert rel(m.factor_of_safety, 7.13) < 0.01  # Eq. 4
    assert rel(m.buckling_load, 15.52) < 0.01  # Eq. 5, Table I


@pytest.mark.parametrize(("name", "paper_deg"), [("long", 40), ("short", 17), ("combined", 57)])
def test_max_deflection_matches_paper_within_one_degree(name: str, paper_deg: float) -> None:
    assert abs(math.degrees(mechanics(load_design(name)).max_deflection) - paper_deg) < 1.0


def test_domain_notes_derived_numbers() -> None:
    d = load_design("long")
    m = mechanics(d)
    assert rel(m.I_primary, 1.8e-17) < 1e-9
    assert rel(m.K_primary, 2.44e-3) < 0.01
    assert rel(m.K_auxiliary, 0.68) < 0.01
    assert rel(m.K_torsion, 0.25) < 0.02
    assert rel(m.K_auxiliary / m.K_primary, 280) < 0.01
    assert rel(m.K_primary * m.theta_i_max, 5.8e-5) < 0.01  # moment at the motion limit
    # ≈ 2 g of tube plus magnets (DOMAIN.md §1); the cuts remove only a few percent
    assert 1.85e-3 < m.tube_mass < 1.99e-3


def test_cli_json_has_the_documented_keys() -> None:
    out = subprocess.run([*TWIN, "design", "long", "--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    for key in ("sigma_max_MPa", "factor_of_safety", "buckling_load_N", "theta_i_max_deg"):
        assert isinstance(report[key], float)
    assert set(report["stiffness_Nm_per_rad"]) == {"primary", "auxiliary", "torsion"}
    assert report["mass_g"] == pytest.approx(2.097, abs=0.01)
    # a figure the report cannot give is null, not a string in a number's place; why, beside it
    assert report["load_capacity_bending_N"] is None
    assert report["not_computed"]["load_capacity_bending_N"].startswith("not computed")
    assert report["stiffness_of"].startswith("one flexure pair")
    assert report["warnings"] == []


@pytest.mark.parametrize("name", ["long", "short", "combined"])
def test_the_report_sets_the_papers_figures_beside_its_own(name: str) -> None:
    report = design_report(load_design(name))
    assert set(report["paper"]) >= {"sigma_max_MPa", "factor_of_safety", "max_deflection_deg"}
    for key, theirs in report["paper"].items():
        tolerance = 1.0 if key == "max_deflection_deg" else 0.01 * theirs  # degrees; 1 %
        assert report[key] == pytest.approx(theirs, abs=tolerance), key
    assert f"(paper {report['paper']['factor_of_safety']:g})" in format_report(report)


def test_an_edited_copy_under_the_papers_name_is_not_set_beside_the_paper(tmp_path) -> None:
    edited = _edited(tmp_path, "flexure.width_um", "80")
    assert design_report(load_design(edited))["paper"] == {}


BAD_DESIGNS = [
    ("tube.outer_radius_mm", "-1.5", "tube.outer_radius_mm"),
    ("tube.length_mm", "0", "tube.length_mm"),
    ("tube.inner_radius_mm", "1.6", "inner_radius_mm must be smaller"),
    ("tube.segments", "0", "tube.segments"),
    ("tube.segments", '"many"', "tube.segments"),
    ("flexure.cut_width_um", "2000", "cut_width_um must be smaller"),
    ("tube.segments", "40", "do not fit"),
    # a 10 µm wall under 60 µm flexures: they would bend across the wall (primary stiffer)
    ("tube.inner_radius_mm", "1.49", "must be thinner than the wall"),
    # magnets no magnet can be: 4e9 A/m (N48: 1.1e6), 8e8 kg/m³, a 900 mm ring of 0.08 g
    ("magnets.dipole_moment_Am2", "50", "more than a 10.8 mm³ magnet holds"),
    ("magnets.mass_g", "9000", "magnets weigh 3000-12000"),
    ("magnets.thickness_mm", "900", "in a 9.72e+03 mm³ magnet is 8.23 kg/m³"),
]


def _edited(tmp_path, key: str, value: str):
    section, field = key.split(".")
    lines = load_text("long").splitlines()
    current = None
    for i, line in enumerate(lines):
        if line.startswith("["):
            current = line.strip("[] ").split("]")[0]
        elif current == section and line.split("=")[0].strip() == field:
            lines[i] = f"{field} = {value}"
    path = tmp_path / "bad.toml"
    path.write_text("\n".join(lines))
    return path


def load_text(name: str) -> str:
    from twin.paths import DESIGNS

    return (DESIGNS / f"{name}.toml").read_text()


@pytest.mark.parametrize(("key", "value", "expected"), BAD_DESIGNS)
def test_bad_design_is_one_line_exit_two(tmp_path, key: str, value: str, expected: str) -> None:
    path = _edited(tmp_path, key, value)
    out = subprocess.run([*TWIN, "design", str(path)], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_a_shipped_name_beside_a_folder_of_that_name_is_the_shipped_design(tmp_path) -> None:
    (tmp_path / "long").mkdir()  # it read "design file long is not a regular file"
    out = subprocess.run([*TWIN, "design", "long"], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("design long: L = 70 mm")


def test_unknown_key_and_missing_file(tmp_path) -> None:
    path = tmp_path / "extra.toml"
    path.write_text(load_text("long") + "\n[extra]\nfoo = 1\n")
    out = subprocess.run([*TWIN, "design", str(path)], capture_output=True, text=True)
    assert out.returncode == 2 and "unknown key 'extra'" in out.stderr
    out = subprocess.run(
        [*TWIN, "design", str(tmp_path / "nope.toml")], capture_output=True, text=True
    )
    assert out.returncode == 2 and "does not exist" in out.stderr
    # a misspelt key: it was named as the key it should have been, missing
    misspelt = tmp_path / "misspelt.toml"
    misspelt.write_text(load_text("long").replace("length_mm = 70", "length_m = 70", 1))
    out = subprocess.run([*TWIN, "design", str(misspelt)], capture_output=True, text=True)
    assert out.returncode == 2 and "unknown key 'tube.length_m'" in out.stderr, out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["extra.toml", "misspelt.toml"]
