"""The ROS graph around the node's inputs: publishers on an input topic that its subscription cannot hear.

A planner whose plan publisher is BEST_EFFORT (the plan subscription is RELIABLE), or that publishes another
message type on the topic, is matched by nothing: its plans never arrive while the robot runs them. The node
fails safe while such a publisher is there, and after it left until the topic is heard again (`latched`).
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSCompatibility, qos_check_compatible
from rclpy.subscription import Subscription

# how a latched unheard-publisher reason ends once that publisher has left (what it sent may still run)
GONE = " (gone now, but what it sent may still be in use: until the watchdog hears this topic again)"
PUBLISHER_WATCH_PERIOD = 1.0  # s of steady time between looks at the input topics' publishers


def type_name(msg_type: Any) -> str:
    """A message class's ROS type name as the graph reports it: 'trajectory_msgs/msg/JointTrajectory'."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def unheard_publishers(node: Node, subscriptions: list[Subscription]) -> dict[str, str]:
    """Input topic -> why one or more of its publishers cannot reach the subscription: another message type,
    or QoS that rmw says cannot match (a WARNING, policies it cannot tell, is not counted)."""
    unheard: dict[str, str] = {}
    for sub in subscriptions:
        ours = type_name(sub.msg_type)
        reasons = []
        for pub in node.get_publishers_info_by_topic(sub.topic_name):
            who = ("a publisher (its node not discovered yet)" if pub.node_name == "_NODE_NAME_UNKNOWN_" else
                   f"publisher of node '{pub.node_namespace.rstrip('/')}/{pub.node_name}'")
            if pub.topic_type != ours:
                reasons.append(f"{who} sends {pub.topic_type}, the watchdog reads {ours}")
                continue
            compatibility, why = qos_check_compatible(pub.qos_profile, sub.qos_profile)
            if compatibility == QoSCompatibility.ERROR:
                why = "; ".join(part.strip() for part in why.split(";") if part.strip())
                reasons.append(f"{who} has QoS the watchdog's subscription cannot match ({why}; "
                               f"it offers {pub.qos_profile.reliability.name} {pub.qos_profile.durability.name}, "
                               f"the watchdog requests {sub.qos_profile.reliability.name} "
                               f"{sub.qos_profile.durability.name})")
        if reasons:
            unheard[sub.topic_name] = f"'{sub.topic_name}' has publishers the watchdog cannot hear: " + "; ".join(
                reasons)
    return unheard


def latched(before: dict[str, str], now: dict[str, str], latching: set[str]) -> dict[str, str]:
    """The unheard publishers to fail safe for: those there now, and those gone since `before` on a topic in
    `latching` (marked GONE: what they sent may still be in use); a gone one elsewhere is dropped
    (robot_description: sent once, latched by its publisher, nothing is heard on it again)."""
    result = {**before, **now}
    for topic, reason in list(result.items()):
        if topic in now or reason.endswith(GONE):
            continue
        if topic in latching:
            result[topic] = reason + GONE
        else:
            del result[topic]
    return result


class PublisherWatch:
    """The node's input subscriptions and what the graph last said of their publishers.

    Looked at on the ROS graph every PUBLISHER_WATCH_PERIOD and on the middleware's incompatible QoS or type
    events (`look`); a planner that sent one plan and left (`ros2 topic pub --once`) leaves that plan running,
    so its reason stays (latched, GONE) until a message arrives on the topic from a publisher the node hears
    (`heard`); not on robot_description, which its publisher sends once, latched, so nothing would clear it."""

    def __init__(self) -> None:
        self.inputs: list[Subscription] = []
        self.now: dict[str, str] = {}  # the last look at the graph
        self.latching: set[str] = set()  # topics whose unheard publishers stay an ERROR after they leave

    def add(self, subscription: Subscription, latch: bool) -> None:
        self.inputs.append(subscription)
        if latch:
            self.latching.add(subscription.topic_name)

    def look(self, node: Node, before: dict[str, str]) -> dict[str, str]:
        """The unheard publishers to fail safe for, after a look at the graph now (`before`: the last answer)."""
        self.now = unheard_publishers(node, self.inputs)
        return latched(before, self.now, self.latching)

    def heard(self, node: Node, topic: str) -> bool:
        """A message arrived on `topic` while it is latched: whether every publisher on it that the node cannot
        hear has gone, looked up on the graph now, not at the last periodic look (a plan sent right after that
        publisher left is the one the controller runs)."""
        still = unheard_publishers(node, [s for s in self.inputs if s.topic_name == topic])
        self.now = {**{t: r for t, r in self.now.items() if t != topic}, **still}
        return topic not in still
