"""What the URDF says that pinocchio does not keep or silently drops: joint types, mimic tags, links without
collision geometry and <collision> elements the parser could not read.

Pure core (xml.etree, pinocchio). Each check turns a URDF that would leave part of the robot unchecked, or checked
the wrong way, into an InputError naming the joint or link, rather than a model that loads and is wrong.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from paci_watchdog.core.errors import InputError


@dataclass(frozen=True)
class Mimic:
    """follower = multiplier * leader + offset (URDF <mimic>), with the leader resolved to a free joint."""

    follower: str
    leader: str
    multiplier: float
    offset: float


def urdf_root(urdf_xml: str | None) -> ET.Element | None:
    """The URDF's XML, parsed once for what pinocchio does not keep (mimic tags, links without collision)."""
    if not urdf_xml:
        return None
    try:
        return ET.fromstring(urdf_xml)
    except ET.ParseError as exc:
        raise InputError(f"cannot parse the URDF's XML for mimic joints: {exc}") from exc


def urdf_joint_types(root: ET.Element | None) -> dict[str, str]:
    """Joint name -> URDF type (revolute, continuous, prismatic, fixed, ...), as the controller reads them: the
    robot's own <joint> elements (a <transmission> names joints too, without a type)."""
    if root is None:
        return {}
    return {str(j.get("name")): str(j.get("type")) for j in root.findall("joint")
            if j.get("name") is not None and j.get("type") is not None}


def check_joint_types(joint_names: Sequence[str], is_continuous: np.ndarray, urdf_types: Mapping[str, str]) -> None:
    """The joint type the controller reads (URDF `continuous`: its approach start wraps) is the type the model
    has: pinocchio turns a URDF continuous joint into an unbounded one (RUBX.., nq=2), a revolute one into RX..
    A URDF that says otherwise than the loaded model (a loader's own edit) is refused, naming the joint."""
    for name, continuous in zip(joint_names, is_continuous, strict=True):
        urdf_type = urdf_types.get(name)
        if urdf_type is not None and (urdf_type == "continuous") != bool(continuous):
            raise InputError(f"joint '{name}' is {urdf_type} in the URDF but "
                             f"{'continuous' if continuous else 'bounded'} in the loaded model: the controller "
                             "wraps the approach start of continuous joints only, so the two must agree")


def links_without_collision(root: ET.Element | None) -> list[str]:
    """Links the URDF draws (<visual>) but gives no <collision> geometry: nothing of them is checked. Said in
    diagnostics, not refused: a part inside another link's geometry needs none (the safety claim assumes the
    collision geometry contains the robot)."""
    if root is None:
        return []
    return [str(link.get("name")) for link in root.iter("link")
            if link.find("visual") is not None and link.find("collision") is None]


def check_collisions_loaded(root: ET.Element | None, model: pin.Model, collision_model: pin.GeometryModel | None
                             ) -> None:
    """Every <collision> of the URDF became a collision geometry: the URDF parser drops one it cannot read (a
    radius "nan", a mesh scale it cannot parse) with a line on stderr and loads the rest, which would leave that
    link unchecked without a word. InputError naming the links."""
    if root is None or collision_model is None:
        return
    loaded: dict[str, int] = {}
    for geometry in collision_model.geometryObjects:
        name = model.frames[geometry.parentFrame].name
        loaded[name] = loaded.get(name, 0) + 1
    dropped = [f"{link.get('name')} ({len(link.findall('collision')) - loaded.get(str(link.get('name')), 0)} of "
               f"{len(link.findall('collision'))})" for link in root.iter("link")
               if len(link.findall("collision")) > loaded.get(str(link.get("name")), 0)]
    if dropped:
        raise InputError(f"the URDF parser could not read the <collision> geometry of links {', '.join(dropped)} "
                         "(a malformed number or size, or a shape it does not support such as <capsule>?): they "
                         "would not be checked")


def parse_mimic(root: ET.Element | None) -> list[Mimic]:
    """The URDF's <mimic> tags, read from the XML (pinocchio only keeps them with mimic=True, which turns
    the follower into a JointModelMimic without its own coordinate; the loaders here do not use it)."""
    if root is None:
        return []
    out = []
    for joint in root.iter("joint"):
        tag = joint.find("mimic")
        if tag is None or joint.get("name") is None:
            continue
        try:
            multiplier = float(tag.get("multiplier", 1.0))
            offset = float(tag.get("offset", 0.0))
        except ValueError as exc:
            raise InputError(f"joint '{joint.get('name')}' has a malformed <mimic>: {exc}") from exc
        follower, leader = joint.get("name"), tag.get("joint")
        if follower is None or leader is None or not (np.isfinite(multiplier) and np.isfinite(offset)):
            raise InputError(f"joint '{follower}' has a malformed <mimic> (needs joint=, finite "
                             "multiplier and offset)")
        out.append(Mimic(follower, leader, multiplier, offset))
    return out


def resolve_mimic(mimics: list[Mimic], coords: Mapping[str, int]) -> dict[str, Mimic]:
    """Followers keyed by name, each resolved to a leader that is itself free (chains are composed).

    A follower that is not a model joint (a fixed joint) is ignored; a leader that is not one is an error.
    """
    direct = {m.follower: m for m in mimics if m.follower in coords}
    for m in direct.values():
        if m.leader not in coords:
            raise InputError(f"joint '{m.follower}' mimics '{m.leader}', which is not a movable joint of the model")
    resolved = {}
    for name, m in direct.items():
        multiplier, offset, leader, seen = m.multiplier, m.offset, m.leader, {name}
        while leader in direct:
            if leader in seen:
                raise InputError(f"mimic joints form a cycle through '{leader}'")
            seen.add(leader)
            up = direct[leader]
            multiplier, offset, leader = multiplier * up.multiplier, multiplier * up.offset + offset, up.leader
        resolved[name] = Mimic(name, leader, multiplier, offset)
    return resolved
