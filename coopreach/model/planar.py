"""The planar arms of the source decks: their parameters, in one place, and their URDF.

Each arm is a serial chain of revolute joints about the world z axis. Link k has length
``L[k]`` [m], mass ``m[k]`` [kg] and centroidal moment of inertia ``I[k]`` about z [kg·m²],
with its centre of mass at mid-link (SPEC §2). The end point is the frame ``end_point`` at
the tip of the last link. Gravity acts along −z, so g(q) = 0 for these arms.

The URDF files in ``urdf/`` are generated from :data:`PLANAR_ARMS` and :data:`ORACLE_ARMS`
by :func:`planar_urdf` (``python -m coopreach.model.planar`` rewrites them); a test checks that they
match.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

URDF_DIR = Path(__file__).resolve().parents[2] / "urdf"
"""The repository's folder of built-in URDFs (written by :func:`write_planar_urdfs`)."""
END_POINT_FRAME = "end_point"
LINK_WIDTH = 0.03
"""Width and height of the drawn link boxes [m]; visual only."""
AXIAL_INERTIA_RATIO = 0.01
"""ixx / izz of each link (a slender bar along x). Irrelevant to planar motion, but it keeps
each 3-D inertia tensor positive definite and physically valid (triangle inequality)."""


@dataclass(frozen=True)
class PlanarArmParameters:
    """Geometry and inertia of one planar arm (SPEC §2).

    Attributes
    ----------
    name : str
        Model name and URDF file stem, e.g. ``"planar_2link_a"``.
    lengths, masses, inertias : tuple of float, shape (n,)
        Link lengths [m], masses [kg], centroidal inertias about z [kg·m²].
    source : str
        Where the numbers come from.
    """

    name: str
    lengths: tuple[float, ...]
    masses: tuple[float, ...]
    inertias: tuple[float, ...]
    source: str

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.lengths)

    @property
    def reach(self) -> float:
        """Largest distance of the end point from the shoulder [m]."""
        return float(sum(self.lengths))


PLANAR_ARMS: dict[str, PlanarArmParameters] = {
    p.name: p
    for p in (
        PlanarArmParameters(
            "planar_2link_a", (0.2, 0.2), (12.27, 2.083), (0.1149, 0.0144), "seed 000"
        ),
        PlanarArmParameters(
            "planar_2link_b", (0.28, 0.28), (1.407, 1.108), (9.758e-3, 7.73e-3), "seed 001"
        ),
        PlanarArmParameters(
            "planar_4link",
            (0.28, 0.28, 0.095, 0.09),
            (1.407, 1.078, 0.242, 0.0255),
            (9.758e-3, 7.73e-3, 2.004e-4, 1.78e-5),
            "seed 001",
        ),
    )
}


ORACLE_ARMS: dict[str, PlanarArmParameters] = {
    p.name: p
    for p in (
        # inertia about the joint: I + m (L/2)² = 0.75 + 1 · 0.25 = 1 kg·m², exactly in binary
        PlanarArmParameters("linear_1dof", (1.0,), (1.0,), (0.75,), "SPEC §7"),
    )
}
"""The single-link arm of SPEC §7's linear oracle: 1 kg·m² about its joint, g(q) = 0. Not a
built-in arm of the decks (load it by path: ``URDF_DIR / "linear_1dof.urdf"``)."""


def _origin(x: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


def planar_robot(params: PlanarArmParameters):  # noqa: ANN201 - yourdfpy type
    """Build the yourdfpy ``Robot`` of a planar arm."""
    import yourdfpy as y

    grey = y.Material(name="grey", color=y.Color(rgba=np.array([0.6, 0.6, 0.65, 1.0])))
    links = [y.Link(name="base")]
    joints = []
    parent, offset = "base", 0.0
    for k, (L, m, Izz) in enumerate(
        zip(params.lengths, params.masses, params.inertias, strict=True), start=1
    ):
        inertia = np.diag([AXIAL_INERTIA_RATIO * Izz, Izz, Izz])
        box = y.Geometry(box=y.Box(size=np.array([L, LINK_WIDTH, LINK_WIDTH])))
        hub = y.Geometry(cylinder=y.Cylinder(radius=LINK_WIDTH, length=LINK_WIDTH * 1.2))
        links.append(
            y.Link(
                name=f"link{k}",
                inertial=y.Inertial(origin=_origin(L / 2), mass=m, inertia=inertia),
                visuals=[
                    y.Visual(name=f"link{k}_bar", origin=_origin(L / 2), geometry=box,
                             material=grey),
                    y.Visual(name=f"link{k}_hub", origin=_origin(0.0), geometry=hub,
                             material=grey),
                ],
            )
        )
        joints.append(
            y.Joint(
                name=f"joint{k}",
                type="revolute",
                parent=parent,
                child=f"link{k}",
                origin=_origin(offset),
                axis=np.array([0.0, 0.0, 1.0]),
                limit=y.Limit(effort=100.0, velocity=20.0, lower=-2 * np.pi, upper=2 * np.pi),
            )
        )
        parent, offset = f"link{k}", L
    links.append(y.Link(name=END_POINT_FRAME))
    joints.append(
        y.Joint(name=f"{END_POINT_FRAME}_joint", type="fixed", parent=parent,
                child=END_POINT_FRAME, origin=_origin(offset))
    )
    return y.Robot(name=params.name, links=links, joints=joints, materials=[grey])


def planar_urdf(params: PlanarArmParameters) -> str:
    """Return the URDF text of a planar arm, generated from its parameters."""
    from xml.dom import minidom

    import yourdfpy as y

    raw = y.URDF(robot=planar_robot(params), build_scene_graph=False,
                 load_meshes=False).write_xml_string()
    text = raw.decode() if isinstance(raw, bytes) else raw
    pretty = minidom.parseString(text).toprettyxml(indent="  ")
    registry = "ORACLE_ARMS" if params.name in ORACLE_ARMS else "PLANAR_ARMS"
    header = (
        f"<!-- {params.name}: generated by coopreach.model.planar from {registry} "
        f"({params.source}); do not edit, run `python -m coopreach.model.planar` -->\n"
    )
    first, _, rest = pretty.partition("\n")
    return first + "\n" + header + rest


def write_planar_urdfs(directory: str | Path) -> list[Path]:
    """Write every arm of :data:`PLANAR_ARMS` and :data:`ORACLE_ARMS` as ``<name>.urdf``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for params in (*PLANAR_ARMS.values(), *ORACLE_ARMS.values()):
        path = directory / f"{params.name}.urdf"
        path.write_text(planar_urdf(params))
        paths.append(path)
    return paths


if __name__ == "__main__":  # pragma: no cover - maintenance entry point
    for written in write_planar_urdfs(URDF_DIR):
        print(written)
