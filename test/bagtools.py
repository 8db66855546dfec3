"""Independent readings of a bag for the tests: per-topic counts by rosbags' AnyReader and
by the `mcap` reader with mcap_ros2's decoder, the QoS of metadata.yaml, every message."""

from collections.abc import Iterator
from pathlib import Path

import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from space_id_bringup.bags.recovery import storage_files
from space_id_bringup.bags.typestore import jazzy_typestore


def read_messages(path: str | Path) -> Iterator[tuple[str, str, int, object]]:
    """(topic, msgtype, log time ns, deserialized message) in log-time order, via AnyReader."""
    with AnyReader([Path(path)], default_typestore=jazzy_typestore()) as reader:
        for connection, stamp_ns, raw in reader.messages():
            yield (connection.topic, connection.msgtype, stamp_ns,
                   reader.deserialize(raw, connection.msgtype))


def topic_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic found by reading the whole bag with AnyReader (0 for empty topics)."""
    with AnyReader([Path(path)], default_typestore=jazzy_typestore()) as reader:
        counts = dict.fromkeys(sorted({c.topic for c in reader.connections}), 0)
        for connection, _, _ in reader.messages():
            counts[connection.topic] += 1
    return counts


def mcap_topic_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic by the independent `mcap` reader, decoding every message.

    Each message goes through mcap_ros2's DecoderFactory, so a schema or CDR that only
    rosbags understands raises here. `path` is the bag folder or an .mcap file.
    """
    counts: dict[str, int] = {}
    files = storage_files(Path(path), '.mcap')
    if not files:
        raise FileNotFoundError(f'no .mcap file in {path}')
    for file in files:
        with file.open('rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            for channel in (summary.channels.values() if summary else ()):
                counts.setdefault(channel.topic, 0)
            for _, channel, _, _ in reader.iter_decoded_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return dict(sorted(counts.items()))


def bag_qos(path: str | Path) -> dict[str, list]:
    """Per topic, the offered QoS profiles of metadata.yaml, parsed back to dicts.

    Version 9 stores them as a YAML list; older bags as a YAML string, parsed here too.
    """
    path = Path(path)
    metafile = path if path.is_file() else path / 'metadata.yaml'
    info = yaml.safe_load(metafile.read_text(encoding='utf-8'))['rosbag2_bagfile_information']
    result: dict[str, list] = {}
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        profiles = meta.get('offered_qos_profiles') or []
        if isinstance(profiles, str):
            profiles = yaml.safe_load(profiles) or []
        result.setdefault(meta['name'], []).extend(profiles)
    return result
