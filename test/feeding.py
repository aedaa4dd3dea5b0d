"""Sessions fed ROS messages in tests as the node feeds them: decoded once at the edge (ros/decode.Edge),
the records handed to WatchdogSession.feed."""

from __future__ import annotations

import weakref

from paci_watchdog.ros.decode import Edge
from paci_watchdog.session.records import RobotDescription
from paci_watchdog.session.session import WatchdogSession

_EDGES: weakref.WeakKeyDictionary[WatchdogSession, Edge] = weakref.WeakKeyDictionary()


def edge(session: WatchdogSession) -> Edge:
    """The session's one edge (one MarkerArray layout cache per session, as in the node)."""
    found = _EDGES.get(session)
    if found is None:
        found = _EDGES[session] = Edge(session)
    return found


def described(session: WatchdogSession, urdf_xml: str) -> str | None:
    """Feed a robot_description (no package directories); the error it left, None when the model was taken."""
    session.feed(RobotDescription(urdf_xml, ()), 0)
    return session.robot_error
