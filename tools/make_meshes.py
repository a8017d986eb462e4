"""Make the example cases' meshes in cases/meshes/ from trimesh's primitives, so the files are
reproducible: ``python tools/make_meshes.py`` (the bend's tank needs manifold3d for the union
of its boxes: ``pip install manifold3d``).

- ``pier_cylinder.stl``: a circular pier, radius 0.05 m, standing from 0.1 m below the floor to
  above the rim (cases/pier_dambreak_3d.toml);
- ``slope_1in3.stl``: the solid under a 2D dam break's raised floor and its 1:3 slope, extruded
  over z = -0.5 .. 0.5 m (cases/slope_dambreak_2d.toml);
- ``bend_tank.stl``: the inside of the paper's bend (reservoir, first reach, bend square and
  second reach, from mpsflow.geometry.bend_boxes with the default [bend]) as one closed
  surface (cases/meshes/bend_h058.toml, the mesh-path benchmark).
"""

from pathlib import Path

import numpy as np
import trimesh

OUT = Path(__file__).resolve().parents[1] / "cases" / "meshes"


def pier() -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=0.05, height=0.8, sections=64)
    m.apply_translation([1.0, 0.3, 0.3])  # z = -0.1 .. 0.7
    return m


def slope() -> trimesh.Trimesh:
    """A raised floor 0.3 m high for x < 0.5 m, then down 1:3 to the floor at x = 1.4 m."""
    profile = np.array([[-0.1, -0.1], [1.4, -0.1], [1.4, 0.0], [0.5, 0.3], [-0.1, 0.3]])
    pts = np.vstack([np.c_[profile, np.full(len(profile), -0.5)], np.c_[profile, np.full(len(profile), 0.5)]])
    return trimesh.convex.convex_hull(pts)


def bend_tank() -> trimesh.Trimesh:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    from mpsflow.config import SCHEMA
    from mpsflow.geometry import bend_boxes

    b = {k: key.default for k, key in SCHEMA["bend"].items()}
    b["channel_wall_height"] = b["reservoir_height"] - b["channel_bottom"]
    b["channel_offset"] = b["reservoir_width"] / 2.0
    boxes = [trimesh.creation.box(bounds=[lo, hi]) for lo, hi in bend_boxes(b)]
    return trimesh.boolean.union(boxes, engine="manifold")


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, make in (("pier_cylinder.stl", pier), ("slope_1in3.stl", slope), ("bend_tank.stl", bend_tank)):
        m = make()
        assert m.is_watertight and m.volume > 0, name
        m.export(OUT / name)
        print(f"{OUT / name}: {len(m.faces)} triangles, volume {m.volume:.4g} m^3")


if __name__ == "__main__":
    main()
