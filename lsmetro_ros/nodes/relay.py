"""``relay``: republishes every message of one topic unchanged (raw CDR bytes in and out).

The transport's own cost, for the globalizer benchmark (``lsmetro bench globalizer``): the
same three processes with this node instead of the globalizer measure what DDS alone takes.

Parameters:

* ``input_topic`` (str, ``'/scanner/points'``), ``output_topic`` (str, ``'/relay/points'``).
* ``msg_type`` (str, ``'sensor_msgs/msg/PointCloud2'``): the topics' message type.
* ``depth`` (int, 10): reliable keep-last queue depth of both ends.

Example::

    relay --ros-args -p input_topic:=/scanner/points -p output_topic:=/relay/points
"""
from __future__ import annotations

from rclpy.node import Node

from lsmetro_ros.io.messages import message_class
from lsmetro_ros.nodes import _common as C
from lsmetro_ros.nodes._serialized import publish_serialized, take_in_place

PARAMS = {
    'input_topic': C.Param('/scanner/points', 'topic of the messages relayed', read_only=True,
                           check=C.TOPIC),
    'output_topic': C.Param('/relay/points', 'topic they are published on', read_only=True,
                            check=C.TOPIC),
    'msg_type': C.Param('sensor_msgs/msg/PointCloud2', "the topics' message type",
                        read_only=True),
    'depth': C.Param(10, 'reliable keep-last queue depth of both ends', '[1, 100000]',
                     read_only=True),
}


class RelayNode(Node):
    """Raw subscription -> the same bytes published."""

    def __init__(self, **kwargs):
        super().__init__('relay', **kwargs)
        p = C.declare_params(self, PARAMS)
        cls = message_class(p['msg_type'])
        qos = C.qos_subscriber(int(p['depth']))
        self.count = 0
        self.pub = self.create_publisher(cls, p['output_topic'], qos)
        take_in_place(self.create_subscription(cls, p['input_topic'], self._on_msg, qos,
                                               raw=True))

    def _on_msg(self, raw) -> None:        # bytes, or a memoryview (in-place take)
        publish_serialized(self.pub, raw)
        self.count += 1


def main(args=None) -> int:
    return C.run_node(RelayNode, args)     # with nodes/_dds.prepare


if __name__ == '__main__':
    raise SystemExit(main())
