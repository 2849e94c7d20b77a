"""Checks of a URDF file before Pinocchio sees it: sizes, tree structure and numbers.

Pinocchio's URDF parser (urdfdom, then a recursive walk of the link tree) crashes on some
inputs and silently misreads others. On this project's machine (pin 4.1, 8 MB stack) a chain
of ~3,800 joints overflows the stack of ``pinocchio::urdf::details::parseTree`` (a segfault),
``createData`` allocates about 32·nv³ bytes (8 GB at nv = 640), a kinematic loop gives a
model without joints, and an ``<inertial>`` that urdfdom cannot read (no ``<mass>``, a missing
inertia attribute, a NaN origin) is dropped with a line on stderr, leaving a 0 kg link.

:func:`check_urdf` reads the file once, refuses all of that with a :class:`ModelError`, and
returns the XML re-serialised from the checked tree: that text is what Pinocchio parses, so
entity tricks, tabs in attributes or encodings cannot make it read something else.

Size limits: the module constants are the defaults; an environment variable
``COOPREACH_URDF_MAX_<NAME>`` (``BYTES``, ``LINKS``, ``JOINTS``, ``DEPTH``, ``DOFS``)
overrides a constant, and a :class:`UrdfLimits` passed to
:func:`coopreach.model.load_robot_model` overrides both.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..exceptions import ModelError
from .planar import PLANAR_ARMS

MAX_URDF_BYTES = 20 * 2**20
"""Largest URDF file read [bytes]: 20 MiB; the largest URDF of example-robot-data
(tiago_dual) has 0.2 MB."""
MAX_URDF_LINKS = 1000
"""Most ``<link>`` elements (tiago_dual has 130, Talos 60)."""
MAX_URDF_JOINTS = 1000
"""Most ``<joint>`` elements, fixed ones included (tiago_dual has 129, Talos 59)."""
MAX_URDF_DEPTH = 200
"""Most joints on one root-to-leaf chain (tiago: 21, Talos: 14). Pinocchio's parser recurses
once per joint and overflowed an 8 MB stack between 3,760 and 3,780 joints (1 MB: ~480)."""
MAX_URDF_DOFS = 256
"""Most degrees of freedom nv (tiago_dual: 101, Talos: 32). ``createData`` allocates about
32·nv³ bytes: 0.54 GB at 256, 2 GB at 400, 32 GB at 1,000."""
MAX_XML_DEPTH = 100
"""Deepest element nesting (example-robot-data's URDFs nest at most 7 deep); not configurable,
it guards the recursive XML writer (Python) and reader (tinyxml2 stops at 500)."""

JOINT_DOFS = {"revolute": 1, "continuous": 1, "prismatic": 1, "fixed": 0, "floating": 6,
              "planar": 3}
"""The joint types urdfdom knows and the velocity dimension each adds to nv."""

_NUMBER = re.compile(r" *[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
"""A decimal number as urdfdom reads it (leading spaces allowed, trailing ones are not)."""


@dataclass(frozen=True)
class UrdfLimits:
    """Size limits checked before Pinocchio parses a URDF; ``None`` takes the default.

    A default is the environment variable ``COOPREACH_URDF_MAX_<FIELD>`` (e.g.
    ``COOPREACH_URDF_MAX_JOINTS=5000``) when set, else the module constant
    (:data:`MAX_URDF_BYTES`, ...).

    Attributes
    ----------
    max_bytes, max_links, max_joints, max_depth, max_dofs : int or None
        File size [bytes], ``<link>`` and ``<joint>`` elements, joints on the longest chain,
        degrees of freedom (nv).
    """

    max_bytes: int | None = None
    max_links: int | None = None
    max_joints: int | None = None
    max_depth: int | None = None
    max_dofs: int | None = None

    def resolved(self) -> dict[str, int]:
        """Every limit as an int: the field, else the environment variable, else the constant.

        Raises
        ------
        ModelError
            If a limit (field or environment variable) is not an integer >= 1.
        """
        out = {}
        for f in fields(self):
            key = f.name[len("max_"):]
            value, where = getattr(self, f.name), f"UrdfLimits({f.name}=...)"
            if value is None:
                env = f"COOPREACH_URDF_MAX_{key.upper()}"
                value, where = os.environ.get(env), env
                if value is None:
                    out[key] = globals()[f"MAX_URDF_{key.upper()}"]
                    continue
            try:
                limit = int(value)
            except (TypeError, ValueError):
                limit = 0
            if limit < 1 or isinstance(value, (bool, float)):
                raise ModelError(f"{where} must be an integer >= 1; received {value!r}")
            out[key] = limit
        return out


def _too_big(path: Path, found: str, number: int, limit: int, key: str, why: str = "") -> None:
    raise ModelError(
        f"URDF file {path.name!r} has {found}, more than the limit of {limit}{why}; if the "
        f"robot really is that large, raise the limit: load_robot_model(..., "
        f"urdf_limits=UrdfLimits(max_{key}={number})) or the environment variable "
        f"COOPREACH_URDF_MAX_{key.upper()}={number}"
    )


# --------------------------------------------------------------------------------------
# Numbers
# --------------------------------------------------------------------------------------
def _scalar(text: str, owner: str, what: str, path: Path,
            minimum: float | None = None) -> float:
    head = f"{owner} in {path.name} has {what} = {text!r}"
    if _NUMBER.fullmatch(text) is None:
        raise ModelError(f"{head}; expected a decimal number such as 0.25 or 1e-3")
    x = float(text)
    if not np.isfinite(x):
        raise ModelError(f"{head}, which overflows a double; expected a finite number")
    if minimum is not None and x < minimum:
        raise ModelError(f"{head}; expected a number >= {minimum:g}")
    return x


def _vector(text: str, owner: str, what: str, path: Path) -> np.ndarray:
    parts = [p for p in text.split(" ") if p]
    bad = [p for p in parts if _NUMBER.fullmatch(p) is None or not np.isfinite(float(p))]
    if len(parts) != 3 or bad:
        why = f"; {bad[0]!r} is not a finite decimal number" if bad else ""
        raise ModelError(f"{owner} in {path.name} has {what} = {text!r}{why}; expected 3 "
                         "finite numbers separated by spaces")
    return np.array([float(p) for p in parts])


def _origin(el: ET.Element | None, owner: str, path: Path) -> None:
    if el is None:
        return
    for attr in ("xyz", "rpy"):
        if attr in el.attrib:
            _vector(el.attrib[attr], owner, f"<origin {attr}>", path)


def _attrs(el: ET.Element | None, names: tuple[str, ...], owner: str, path: Path,
           minimum: float | None = None) -> dict[str, float]:
    if el is None:
        return {}
    return {a: _scalar(el.attrib[a], owner, f"<{el.tag} {a}>", path, minimum)
            for a in names if a in el.attrib}


def _check_inertial(inertial: ET.Element, owner: str, path: Path) -> None:
    """urdfdom drops an ``<inertial>`` it cannot read (a 0 kg link): refuse it instead."""
    _origin(inertial.find("origin"), owner, path)
    mass = inertial.find("mass")
    if mass is None or "value" not in mass.attrib:
        raise ModelError(
            f"{owner} in {path.name} has an <inertial> without <mass value=...>; urdfdom "
            "would make it a 0 kg link; add the mass [kg] or remove the <inertial>")
    m = _scalar(mass.attrib["value"], owner, "mass", path)
    if m < 0:
        raise ModelError(f"{owner} in {path.name} has mass {m:g}; expected a finite mass >= 0 kg")
    el = inertial.find("inertia")
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    missing = [n for n in names if el is None or n not in el.attrib]
    if missing:
        raise ModelError(
            f"{owner} in {path.name} has an <inertial> whose <inertia> lacks {missing}; "
            "urdfdom would make it a 0 kg link; give all of ixx ixy ixz iyy iyz izz [kg·m²]")
    g = _attrs(el, names, owner, path)
    inertia = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]],
                        [g["ixz"], g["iyz"], g["izz"]]])
    with np.errstate(all="ignore"):  # values near 1e308 overflow in the checks below
        try:
            eig = np.linalg.eigvalsh(inertia)
        except np.linalg.LinAlgError:
            eig = np.full(3, np.nan)
        if not np.all(np.isfinite(eig)):
            raise ModelError(f"{owner} in {path.name} has an inertia tensor too large to "
                             f"handle ({np.abs(inertia).max():.3g} kg·m²); expected physical "
                             "values")
        scale = max(float(np.max(np.abs(eig))), 1e-300)
        # 1e-9 relative: URDF files print inertias with ~6-9 significant digits.
        if eig[0] < -1e-9 * scale or eig[0] + eig[1] < eig[2] * (1 - 1e-6):
            raise ModelError(
                f"{owner} in {path.name} has an invalid inertia tensor with principal "
                f"moments {np.round(eig, 9).tolist()} kg·m²; expected a positive "
                "semi-definite tensor whose moments satisfy the triangle inequality")


def _check_link(link: ET.Element, path: Path) -> None:
    owner = _owner(link)
    inertial = link.find("inertial")
    if inertial is not None:
        _check_inertial(inertial, owner, path)
    for kind in ("visual", "collision"):
        for shape in link.findall(kind):
            where = f"{owner} <{kind}>"
            _origin(shape.find("origin"), where, path)
            geometry = shape.find("geometry")
            for el in [] if geometry is None else list(geometry):
                if el.tag == "box" and "size" in el.attrib:
                    if np.any(_vector(el.attrib["size"], where, "<box size>", path) < 0):
                        raise ModelError(f"{where} in {path.name} has <box size> = "
                                         f"{el.attrib['size']!r}; expected sizes >= 0 m")
                elif el.tag in ("cylinder", "sphere", "capsule"):
                    _attrs(el, ("radius", "length"), where, path, minimum=0.0)
                elif el.tag == "mesh" and "scale" in el.attrib:
                    _vector(el.attrib["scale"], where, "<mesh scale>", path)


def _owner(el: ET.Element) -> str:
    """``link 'name'`` or ``joint 'name'``, the name cut to 60 characters."""
    name = el.get("name") or ""
    return f"{el.tag} {name[:60] + '...' if len(name) > 60 else name!r}"


def _check_joint_numbers(joint: ET.Element, kind: str, path: Path) -> None:
    owner = _owner(joint)
    _origin(joint.find("origin"), owner, path)
    axis = joint.find("axis")
    if axis is not None and "xyz" in axis.attrib:
        a = _vector(axis.attrib["xyz"], owner, "<axis xyz>", path)
        if kind != "fixed" and not np.linalg.norm(a) > 0:
            raise ModelError(f"{owner} in {path.name} has the zero axis {axis.attrib['xyz']!r}; "
                             "expected a non-zero direction such as '0 0 1'")
    limit = joint.find("limit")
    if limit is None and kind in ("revolute", "prismatic"):
        raise ModelError(f"{owner} in {path.name} is {kind} but has no <limit>; add <limit "
                         'effort="..." velocity="..." lower="..." upper="..."/>')
    missing = [a for a in ("effort", "velocity") if limit is not None and a not in limit.attrib]
    if missing:
        raise ModelError(f"{owner} in {path.name} has a <limit> without {missing}; urdfdom "
                         "requires effort [N·m or N] and velocity [rad/s or m/s]")
    lim = _attrs(limit, ("lower", "upper"), owner, path)
    _attrs(limit, ("effort", "velocity"), owner, path, minimum=0.0)
    if "lower" in lim and "upper" in lim and lim["lower"] > lim["upper"]:
        raise ModelError(f"{owner} in {path.name} has lower limit {lim['lower']:g} above upper "
                         f"limit {lim['upper']:g}; swap them")
    _attrs(joint.find("dynamics"), ("damping", "friction"), owner, path, minimum=0.0)
    _attrs(joint.find("mimic"), ("multiplier", "offset"), owner, path)
    _attrs(joint.find("safety_controller"),
           ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"), owner, path)
    _attrs(joint.find("calibration"), ("rising", "falling"), owner, path)


# --------------------------------------------------------------------------------------
# Structure
# --------------------------------------------------------------------------------------
def _xml_depth(root: ET.Element) -> int:
    deepest, stack = 0, [(root, 1)]
    while stack:
        el, depth = stack.pop()
        deepest = max(deepest, depth)
        if depth <= MAX_XML_DEPTH:
            stack.extend((child, depth + 1) for child in el)
    return deepest


def _names(elements: list[ET.Element], tag: str, path: Path) -> list[str]:
    names = []
    seen: set[str] = set()
    for el in elements:
        name = el.get("name")
        if not name:
            raise ModelError(f"URDF file {path.name!r} has a <{tag}> without a name; name it")
        if name in seen:
            raise ModelError(f"URDF file {path.name!r} has two <{tag}> named {name!r}; "
                             "names must be unique")
        seen.add(name)
        names.append(name)
    return names


def _check_mimics(joints: list[ET.Element], path: Path) -> None:
    """Every ``<mimic joint=...>`` names another joint of the file."""
    kinds = {j.get("name"): j.get("type") for j in joints}
    for joint in joints:
        for mimic in joint.findall("mimic"):
            name, leader = joint.get("name"), mimic.get("joint")
            if leader not in kinds:
                raise ModelError(
                    f"joint {name!r} in {path.name} has <mimic joint={leader!r}>, which is not "
                    f"a <joint> of the file; name the joint it follows (one of "
                    f"{sorted(k for k in kinds if k)[:20]}) or remove the <mimic>")
            if leader == name:
                raise ModelError(f"joint {name!r} in {path.name} has a <mimic> of itself; a "
                                 "mimic joint follows another joint: fix or remove the <mimic>")


def mimic_joints(xml: str) -> dict[str, str]:
    """``{joint: the joint it mimics}`` of a URDF text checked by :func:`check_urdf`."""
    root = ET.fromstring(xml)
    return {str(j.get("name")): str(m.get("joint")) for j in root.findall("joint")
            for m in j.findall("mimic")}


def _tree(root: ET.Element, path: Path, limits: dict[str, int]) -> None:
    """Check that links and joints form one tree; check its depth and its DOFs."""
    links = set(_names(root.findall("link"), "link", path))
    joints = root.findall("joint")
    _names(joints, "joint", path)
    parent_of: dict[str, tuple[str, str]] = {}  # child link -> (parent link, joint)
    children: dict[str, list[str]] = {}
    dofs = 0
    for joint in joints:
        name, kind = joint.get("name"), joint.get("type")
        if kind not in JOINT_DOFS:
            raise ModelError(f"joint {name!r} in {path.name} has type {kind!r}; expected one "
                             f"of {sorted(JOINT_DOFS)}")
        dofs += JOINT_DOFS[kind]
        ends = []
        for end in ("parent", "child"):
            el = joint.find(end)
            link = None if el is None else el.get("link")
            if link not in links:
                raise ModelError(
                    f"joint {name!r} in {path.name} has {end} link {link!r}, which is not a "
                    f"<link> of the file; expected one of {sorted(links)[:20]}")
            ends.append(link)
        parent, child = ends
        if parent == child:
            raise ModelError(f"joint {name!r} in {path.name} connects link {parent!r} to "
                             "itself; a joint needs two different links")
        if child in parent_of:
            raise ModelError(
                f"link {child!r} in {path.name} is the child of joints "
                f"{parent_of[child][1]!r} and {name!r}; a URDF is a tree (each link has one "
                "parent joint); remove one")
        parent_of[child] = (parent, name)
        children.setdefault(parent, []).append(child)
        _check_joint_numbers(joint, kind, path)
    _check_mimics(joints, path)
    roots = sorted(links - set(parent_of))
    # Breadth-first from the roots; links never reached sit on a kinematic loop.
    depth = {r: 0 for r in roots}
    frontier = list(roots)
    while frontier:
        nxt = []
        for link in frontier:
            for child in children.get(link, []):
                depth[child] = depth[link] + 1
                nxt.append(child)
        frontier = nxt
    loop = sorted(links - set(depth))
    if loop:
        raise ModelError(
            f"the joints of {path.name} form a kinematic loop through links {loop[:10]}; "
            "a URDF is a tree: one root link, and no chain of joints leads back to a link")
    if len(roots) != 1:
        raise ModelError(f"URDF file {path.name!r} has {len(roots)} root links {roots[:10]} "
                         "(links that no joint has as child); expected one: connect them")
    deepest = max(depth.values())
    if deepest > limits["depth"]:
        _too_big(path, f"a chain of {deepest} joints", deepest, limits["depth"], "depth",
                 " (Pinocchio's parser recurses once per joint and crashes near 3,800 on "
                 "an 8 MB stack)")
    if dofs > limits["dofs"]:
        _too_big(path, f"{dofs} degrees of freedom", dofs, limits["dofs"], "dofs",
                 f" (pin.Data would need about {32 * dofs**3 / 1e9:.3g} GB)")


def check_urdf(path: Path, limits: UrdfLimits | None = None) -> str:
    """The URDF at ``path``, checked and re-serialised for ``pin.buildModelFromXML``.

    Parameters
    ----------
    path : pathlib.Path
        The URDF file.
    limits : UrdfLimits, optional
        Size limits; ``None`` takes the defaults (environment, then module constants).

    Raises
    ------
    ModelError
        A missing, unreadable, oversized or malformed file; a link and joint graph that is not
        one tree; a number that is not finite or out of range; an invalid inertia.
    """
    lim = (limits or UrdfLimits()).resolved()
    if path.is_dir():
        raise ModelError(f"URDF path {str(path)!r} is a folder; pass the path of a .urdf file")
    if not path.is_file():
        raise ModelError(
            f"URDF file not found: {str(path)!r}; pass the path of an existing .urdf file, "
            f"a built-in arm {sorted(PLANAR_ARMS)} or an example-robot-data name")
    try:
        size = path.stat().st_size
        if size > lim["bytes"]:
            _too_big(path, f"{size} bytes", size, lim["bytes"], "bytes")
        with open(path, "rb") as f:
            data = f.read(lim["bytes"] + 1)
    except OSError as exc:
        raise ModelError(f"cannot read URDF file {str(path)!r}: {exc.strerror}") from None
    if len(data) > lim["bytes"]:
        _too_big(path, f"more than {lim['bytes']} bytes", len(data), lim["bytes"], "bytes")
    if b"<!ENTITY" in data:
        raise ModelError(f"URDF file {str(path)!r} declares XML entities; URDF files do not "
                         "use them and Pinocchio's parser would not expand them: remove them")
    try:
        root = ET.fromstring(data)
    except (ET.ParseError, LookupError, ValueError) as exc:
        raise ModelError(
            f"URDF file {str(path)!r} is not well-formed XML ({exc}); fix the file") from None
    if root.tag != "robot":
        raise ModelError(
            f"URDF file {str(path)!r} has root element <{root.tag}>, expected <robot>")
    depth = _xml_depth(root)
    if depth > MAX_XML_DEPTH:
        raise ModelError(f"URDF file {path.name!r} nests elements more than {MAX_XML_DEPTH} "
                         "deep; a URDF nests about 6 deep: remove the extra nesting")
    for tag, key in (("joint", "joints"), ("link", "links")):
        n = len(root.findall(tag))
        if n > lim[key]:
            _too_big(path, f"{n} <{tag}> elements", n, lim[key], key)
    _tree(root, path, lim)
    for link in root.findall("link"):
        _check_link(link, path)
    return ET.tostring(root, encoding="unicode")
