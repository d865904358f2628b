"""Reads an MCAP file that sous wrote with the Python `mcap` and `mcap-ros2-support` packages
(the ROS 2 reader and CDR decoder of the MCAP project), and the ROS 2 YAML beside it.

Reads JSON on stdin: {"mcap": path, "yaml": path}
Writes JSON on stdout: {"profile", "channels": [{"topic", "schema", "encoding"}], "messages":
[{"topic", "log_time", "message"}], "yaml": the YAML document}
"""
import json
import sys

import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def plain(msg):
    """A decoded ROS 2 message as JSON-ready values."""
    if isinstance(msg, (list, tuple)):
        return [plain(m) for m in msg]
    if hasattr(msg, "__slots__"):
        return {k: plain(getattr(msg, k)) for k in msg.__slots__}
    return msg


def main():
    request = json.load(sys.stdin)
    with open(request["mcap"], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        channels = [
            {
                "topic": c.topic,
                "schema": summary.schemas[c.schema_id].name,
                "encoding": c.message_encoding,
            }
            for c in summary.channels.values()
        ]
        messages = [
            {"topic": channel.topic, "log_time": message.log_time, "message": plain(decoded)}
            for _, channel, message, decoded in reader.iter_decoded_messages()
        ]
    with open(request["yaml"]) as f:
        document = yaml.safe_load(f)
    json.dump(
        {"profile": header.profile, "channels": channels, "messages": messages, "yaml": document},
        sys.stdout,
    )


if __name__ == "__main__":
    main()
