"""The committed MJCF files (Menagerie style: one folder per model, each with a scene)."""

from __future__ import annotations

from pathlib import Path

from twin.atomic import write_text
from twin.design import load_design
from twin.model.chain import FIDELITIES, build_chain
from twin.model.mjcf import ModelOptions, build_spec

SHIPPED_DESIGNS = ("long", "short", "combined")
WORKSPACE_RGBA = "0.3 0.5 0.9 0.08"

SCENE = """<mujoco model="{name} scene">
  <include file="{name}.xml"/>
  <statistic center="0 0 0" extent="0.12"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/>
    <global azimuth="120" elevation="-20"/>
  </visual>
  <worldbody>
    <light pos="0 -0.3 0.3" dir="0 1 -1"/>
    <!-- PaCMag's cylindrical workspace (radius = height = 65 mm), drawn only -->
    <geom name="workspace" type="cylinder" size="0.065 0.0325" contype="0" conaffinity="0"
          group="2" rgba="{rgba}"/>
  </worldbody>
</mujoco>
"""


def model_name(design: str, fidelity: str) -> str:
    return f"{design}_{fidelity}"


def generated_files() -> dict[Path, str]:
    """Relative path -> text of every committed MJCF file, freshly generated."""
    files = {}
    for design_name in SHIPPED_DESIGNS:
        design = load_design(design_name)
        for fidelity in FIDELITIES:
            name = model_name(design_name, fidelity)
            spec = build_spec(build_chain(design), design_name, ModelOptions(fidelity=fidelity))
            files[Path(name) / f"{name}.xml"] = spec.to_xml()
            files[Path(name) / "scene.xml"] = SCENE.format(name=name, rgba=WORKSPACE_RGBA)
    return files


def write_assets(out: Path) -> list[Path]:
    written = []
    for relative, text in generated_files().items():
        path = out / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, text, overwrite=True)  # the asset tool regenerates shipped files
        written.append(path)
    return written
