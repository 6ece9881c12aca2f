"""A rosbag2 bag's MCAP file read back with another library than the one that wrote it
(Foxglove's mcap with mcap-ros2-support; mssr_drake writes with rosbags)."""

from collections import defaultdict


def read_bag(path) -> dict:
    """{topic: [(schema name, log time [ns], decoded message), ...]} of an MCAP file."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    by_topic = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            by_topic[channel.topic].append((schema.name, message.log_time, decoded))
    return dict(by_topic)


def stamp(message) -> float:
    """A message's header stamp [s]."""
    return message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec


def estimate_at(messages: dict, log_time: int) -> tuple[float, float]:
    """(x, y) of map → odom → base_link in /tf at ``log_time`` [ns]: the estimate."""
    import math

    tf = {(tr.header.frame_id, tr.child_frame_id): tr
          for _, ns, m in messages["/tf"] if ns == log_time for tr in m.transforms}

    def planar(tr):
        q = tr.transform.rotation
        return (tr.transform.translation.x, tr.transform.translation.y,
                2 * math.atan2(q.z, q.w))

    a, b = planar(tf[("map", "odom")]), planar(tf[("odom", "base_link")])
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1]
