"""Reads an MCAP file that sous wrote with `rosbags` (a ROS-free rosbag2 reader and CDR
deserializer, independent of the MCAP project's packages), registering each channel's message
types from the definitions the file carries, as a ROS 2 bag reader must.

Reads JSON on stdin: {"mcap": path}
Writes JSON on stdout: {"connections": [{"topic", "msgtype"}], "messages": [{"topic",
"log_time", "message"}]}
"""
import json
import sys
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg


def plain(msg):
    """A deserialized message as JSON-ready values (numpy arrays as lists)."""
    if isinstance(msg, (list, tuple)):
        return [plain(m) for m in msg]
    if hasattr(msg, "tolist"):
        return msg.tolist()
    if hasattr(msg, "__dataclass_fields__"):
        return {k: plain(getattr(msg, k)) for k in msg.__dataclass_fields__ if k != "__msgtype__"}
    return msg


def register(typestore, msgtype, msgdef):
    """The types of a ROS 2 `.msg` definition with its dependencies after `=====` lines."""
    parts = msgdef.split("=" * 80 + "\n")
    types = get_types_from_msg(parts[0], msgtype)
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        name = head.removeprefix("MSG: ").strip()
        types.update(get_types_from_msg(body, name))
    typestore.register(types)


def main():
    request = json.load(sys.stdin)
    typestore = get_typestore(Stores.EMPTY)
    with Reader(Path(request["mcap"])) as reader:
        for c in reader.connections:
            register(typestore, c.msgtype, c.msgdef.data)
        messages = [
            {
                "topic": c.topic,
                "log_time": t,
                "message": plain(typestore.deserialize_cdr(raw, c.msgtype)),
            }
            for c, t, raw in reader.messages()
        ]
        connections = [{"topic": c.topic, "msgtype": c.msgtype} for c in reader.connections]
    json.dump({"connections": connections, "messages": messages}, sys.stdout)


if __name__ == "__main__":
    main()
