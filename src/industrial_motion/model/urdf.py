"""URDF text -> the parsed tree and the pieces of a serial chain (urdf_parser_py, checked).

The one URDF parse of the project: :func:`industrial_motion.model.robot.load_robot_from_xml` calls
these, and every other module (collision, snapshots) reads the RobotModel they build.  Poses are
(4, 4) homogeneous matrices, metres; URDF ``rpy`` through :func:`industrial_motion.model.rotations.rpy_matrix`.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from lxml import etree

from industrial_motion.errors import RobotModelError
from industrial_motion.model import rotations

#: URDF joint types this serial-chain model accepts.
MOVABLE_JOINT_TYPES = ("revolute", "continuous", "prismatic")

#: Tolerance on the norm of a URDF joint axis before normalisation (dimensionless).
AXIS_NORM_TOLERANCE = 1e-9


class MalformedUrdf(RobotModelError):
    """The URDF text is not valid XML or violates the URDF schema."""


class NonSerialRobot(RobotModelError):
    """The URDF is not a tree with one serial planning chain (loop, several parents/roots, branch joints)."""


class MissingLink(RobotModelError):
    """A link named by the configuration or a joint does not exist in the URDF."""


class TipNotDownstream(RobotModelError):
    """The planning group's tip link is not a descendant of its base link."""


@dataclass(frozen=True, eq=False)
class Shape:
    """A primitive attached to a link (URDF ``<visual>`` or ``<collision>``).

    Attributes
    ----------
    kind : {"box", "cylinder", "sphere", "mesh"}
    size : tuple of float, m. box: (x, y, z) edge lengths; cylinder: (radius, length), axis
        along the shape's z; sphere: (radius,); mesh: the (x, y, z) scale.
    link_M_shape : (4, 4) array, pose of the shape in its link frame.
    rgba : tuple of 4 float in [0, 1], or None (no material; collision shapes).
    mesh_filename : str or None, only for kind "mesh".
    """

    kind: str
    size: tuple
    link_M_shape: np.ndarray
    rgba: tuple | None = None
    mesh_filename: str | None = None


@dataclass(frozen=True, eq=False)
class ChainJoint:
    """One URDF joint on the base -> tip chain.

    Attributes
    ----------
    name : str
    type : {"revolute", "prismatic", "fixed"} ("continuous" is stored as "revolute")
    parent_link, child_link : str
    parent_M_joint : (4, 4) array, the URDF ``<origin>`` (m).
    axis : (3,) unit vector in the joint frame (zeros for fixed joints).
    index : int, position of the joint in ``RobotModel.joint_names``, -1 if fixed.
    """

    name: str
    type: str
    parent_link: str
    child_link: str
    parent_M_joint: np.ndarray
    axis: np.ndarray
    index: int


def parse_urdf(urdf_xml: str):
    from urdf_parser_py import urdf
    from urdf_parser_py.xml_reflection.core import ParseError, Path

    if not isinstance(urdf_xml, str) or not urdf_xml.strip():
        raise MalformedUrdf("URDF text is empty")
    try:
        root = etree.fromstring(urdf_xml.encode("utf-8"))
    except etree.XMLSyntaxError as exc:
        raise MalformedUrdf(f"URDF is not well-formed XML: {exc}") from exc
    if root.tag != "robot":
        raise MalformedUrdf(f"URDF root element is <{root.tag}>, expected <robot>")
    try:
        robot = urdf.URDF.from_xml(root, Path(urdf.URDF.XML_REFL.tag, tree=etree.ElementTree(root)))
    except (ParseError, ValueError, TypeError, KeyError, AttributeError, AssertionError) as exc:
        raise MalformedUrdf(f"URDF does not follow the URDF schema: {exc}") from exc
    names = [link.name for link in robot.links]
    duplicate = sorted({n for n in names if names.count(n) > 1})
    if duplicate:
        raise MalformedUrdf(f"URDF defines links {duplicate} more than once")
    jnames = [j.name for j in robot.joints]
    duplicate = sorted({n for n in jnames if jnames.count(n) > 1})
    if duplicate:
        raise MalformedUrdf(f"URDF defines joints {duplicate} more than once")
    for j in robot.joints:
        if j.type in ("revolute", "prismatic") and j.limit is None:
            raise MalformedUrdf(f"{j.type} joint {j.name!r} has no <limit> element (URDF requires one)")
        if j.type in ("floating", "planar"):
            raise NonSerialRobot(f"joint {j.name!r} is {j.type}; only revolute, continuous, prismatic and fixed joints form a serial arm")
    return robot


def check_tree(robot):
    """Check that joints form a tree over existing links; return {child_link: joint}."""
    links = {link.name for link in robot.links}
    parent_joint = {}
    for j in robot.joints:
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in links:
                raise MissingLink(f"joint {j.name!r} names {role} link {link!r}, which the URDF does not define")
        if j.child in parent_joint:
            raise NonSerialRobot(
                f"link {j.child!r} is the child of joints {parent_joint[j.child].name!r} and {j.name!r} (closed loop)"
            )
        parent_joint[j.child] = j
    roots = sorted(links - set(parent_joint))
    if len(roots) != 1:
        raise NonSerialRobot(f"URDF must have exactly one root link, found {roots or 'none (cycle)'}")
    for start in parent_joint:
        seen = {start}
        link = start
        while link in parent_joint:
            link = parent_joint[link].parent
            if link in seen:
                raise NonSerialRobot(f"joints form a cycle through link {link!r}")
            seen.add(link)
    return parent_joint


def chain_joints(parent_joint, base_link, tip_link):
    chain = []
    link = tip_link
    while link != base_link:
        if link not in parent_joint:
            raise TipNotDownstream(f"tip_link {tip_link!r} is not downstream of base_link {base_link!r}")
        joint = parent_joint[link]
        chain.append(joint)
        link = joint.parent
    if not chain:
        raise TipNotDownstream(f"tip_link {tip_link!r} equals base_link; the chain has no joint")
    return chain[::-1]


def check_serial(parent_joint, chain, base_link):
    """Every movable joint of the URDF must lie on the base -> tip chain."""
    on_chain = {j.name for j in chain}
    for j in parent_joint.values():
        if j.type in MOVABLE_JOINT_TYPES and j.name not in on_chain:
            raise NonSerialRobot(
                f"movable joint {j.name!r} ({j.parent!r} -> {j.child!r}) is not on the chain from "
                f"{base_link!r} to {chain[-1].child!r}: the robot is not a single serial arm"
            )


def origin_matrix(origin) -> np.ndarray:
    m = np.eye(4)
    if origin is not None:
        xyz = origin.xyz if origin.xyz is not None else (0.0, 0.0, 0.0)
        rpy = origin.rpy if origin.rpy is not None else (0.0, 0.0, 0.0)
        m[:3, :3] = rotations.rpy_matrix(*rpy)
        m[:3, 3] = xyz
    return m


def shape_of(element, materials):
    g = element.geometry
    kind = type(g).__name__.lower()
    mesh_filename = None
    if kind == "box":
        size = tuple(float(x) for x in g.size)
    elif kind == "cylinder":
        size = (float(g.radius), float(g.length))
    elif kind == "sphere":
        size = (float(g.radius),)
    elif kind == "mesh":
        size = tuple(float(x) for x in (g.scale or (1.0, 1.0, 1.0)))
        mesh_filename = g.filename
    else:
        raise MalformedUrdf(f"unsupported geometry {type(g).__name__}")
    rgba = None
    if materials is not None and getattr(element, "material", None) is not None:
        mat = element.material
        color = mat.color if mat.color is not None else (materials.get(mat.name).color if mat.name in materials else None)
        if color is not None:
            rgba = tuple(float(x) for x in color.rgba)
    return Shape(kind, size, frozen_array(origin_matrix(element.origin)), rgba, mesh_filename)


def frozen_array(a) -> np.ndarray:
    """``a`` as a read-only float array."""
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def chain_joints_of(chain):
    """ChainJoint tuple of the URDF joints from base to tip (movable joints indexed in order, unit axes).

    Raises
    ------
    MalformedUrdf
        A movable joint's axis has zero length.
    """
    out = []
    index = 0
    for j in chain:
        origin = frozen_array(origin_matrix(j.origin))
        if j.type in MOVABLE_JOINT_TYPES:
            axis = np.array(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=float)
            norm = float(np.linalg.norm(axis))
            if not norm > AXIS_NORM_TOLERANCE:
                raise MalformedUrdf(f"joint {j.name!r} has axis {axis.tolist()} of zero length")
            kind = "prismatic" if j.type == "prismatic" else "revolute"
            out.append(ChainJoint(j.name, kind, j.parent, j.child, origin, frozen_array(axis / norm), index))
            index += 1
        else:
            out.append(ChainJoint(j.name, "fixed", j.parent, j.child, origin, frozen_array(np.zeros(3)), -1))
    return tuple(out)


def link_shapes(robot, link_names):
    """(visual, collision): read-only mappings link name -> tuple of Shape, for ``link_names``."""
    links = {link.name: link for link in robot.links}
    materials = {m.name: m for m in (robot.materials or []) if m.name}
    visual = {name: tuple(shape_of(v, materials) for v in links[name].visuals if v.geometry is not None)
              for name in link_names}
    collision = {name: tuple(shape_of(c, None) for c in links[name].collisions if c.geometry is not None)
                 for name in link_names}
    return MappingProxyType(visual), MappingProxyType(collision)
