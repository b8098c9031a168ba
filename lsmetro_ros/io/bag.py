"""rosbag2 directories with MCAP storage: write (real CDR bytes) and read, via rosbags or mcap.

A bag is a directory with ``metadata.yaml`` and one ``.mcap`` file, written by
``rosbags.rosbag2.Writer`` (rosbag2 format version 9, storage plugin MCAP), so that
``ros2 bag``, ``rosbags`` and ``mcap`` + ``mcap-ros2-support`` all open it.  Message
definitions come from the rosbags ``ros2_kilted`` type store, which matches the Kilted
wheels' CDR layout byte for byte (a test checks it against rclpy).

The offline tools read bags only through this module::

    for topic, t_ns, msg in read_messages(bag_dir, topics=['/tracker/measurements']):
        ...                                  # msg: a rosbags message (same attributes as rclpy)
    for t_ns, topic, payload in read_payloads(bag_dir):
        ...                                  # payload: the sim-event form (io/messages.py)

Bag timestamps are integer nanoseconds (sim time for simulated bags).
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from lsmetro_ros.errors import FileFormatError, InputError
from lsmetro_ros.io import messages as M

BAG_VERSION = 9


def typestore():
    """The rosbags type store of ROS 2 Kilted (cached)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_KILTED)
    return _TYPESTORE


_TYPESTORE = None


class BagWriter:
    """Write a rosbag2 directory with MCAP storage from serialised CDR bytes.

    Use as a context manager (``close`` on exit writes the MCAP summary and metadata.yaml;
    an exception inside the block still closes the bag so that what was written is kept)::

        with BagWriter(bag_dir) as w:
            w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
            w.write_raw('/clock', t_ns, cdr_bytes)

    ``bag_dir`` must not exist (rosbags never overwrites).  ``compression='zstd'`` compresses
    the MCAP chunks (storage-level, as ``ros2 bag record --storage-preset-profile zstd_fast``;
    every MCAP reader decompresses it transparently); ``'none'`` writes them plain.
    """

    def __init__(self, bag_dir, *, compression: str = 'none',
                 custom_data: dict[str, str] | None = None):
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
        from rosbags.rosbag2.errors import WriterError

        self.path = Path(bag_dir)
        if compression not in ('none', 'zstd'):
            raise InputError('compression', "'none' or 'zstd'", repr(compression))
        try:
            self._writer = Writer(self.path, version=BAG_VERSION,
                                  storage_plugin=StoragePlugin.MCAP)
        except WriterError as e:
            raise FileFormatError(self.path, str(e)) from None
        if compression == 'zstd':
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for k, v in (custom_data or {}).items():
            self._writer.set_custom_data(str(k), str(v))
        self._conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self._open = False

    def open(self) -> BagWriter:
        """Create the directory and the MCAP file."""
        from rosbags.rosbag2.errors import WriterError

        try:
            self._writer.open()
        except WriterError as e:
            raise FileFormatError(self.path, str(e)) from None
        self._open = True
        return self

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message type of the topics added so far."""
        return {t: c.msgtype for t, c in self._conns.items()}

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Register ``topic`` with ``msgtype`` (``'pkg/msg/Name'``); once per topic."""
        if topic in self._conns:
            if self._conns[topic].msgtype != msgtype:
                raise InputError(f'topic {topic}', f'type {self._conns[topic].msgtype}', msgtype)
            return
        ts = typestore()
        if msgtype not in ts.fielddefs:
            raise InputError(f'type of {topic}', 'a ROS 2 Kilted message type', msgtype)
        self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=ts)
        self.counts[topic] = 0

    def write_raw(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        """Append one serialised (CDR) message of a registered ``topic`` at ``t_ns``."""
        conn = self._conns.get(topic)
        if conn is None:
            raise InputError('topic', 'a topic registered with add_topic', topic)
        self._writer.write(conn, int(t_ns), data)
        self.counts[topic] += 1

    def write_msg(self, topic: str, t_ns: int, msg) -> None:
        """Serialise a rosbags message with the Kilted type store and append it."""
        conn = self._conns[topic]
        self.write_raw(topic, t_ns, typestore().serialize_cdr(msg, conn.msgtype))

    def close(self) -> None:
        """Write the MCAP summary and metadata.yaml (idempotent)."""
        if self._open:
            self._open = False
            self._writer.close()


# --- reading ------------------------------------------------------------------------------

def _reader(bag_dir):
    """An open rosbags Reader, or a FileFormatError naming what is wrong with the bag."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    path = Path(bag_dir)
    if not path.exists():
        raise FileFormatError(path, 'no such bag directory')
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        raise FileFormatError(path, 'no metadata.yaml: not a rosbag2 directory, or a recording '
                              'that was not closed (truncated)')
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, FileNotFoundError, OSError, ValueError, KeyError) as e:
        raise FileFormatError(path, f'cannot open bag: {e}') from None
    return reader


def _wrap_iter(path, gen):
    from rosbags.rosbag2.errors import ReaderError

    try:
        yield from gen
    except (ReaderError, OSError, ValueError, EOFError) as e:
        raise FileFormatError(path, f'bag is truncated or corrupt: {e}') from None


def read_raw(bag_dir, topics: Iterable[str] | None = None
             ) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, msgtype, t_ns, cdr_bytes)`` of every message (rosbags reader), log-time order."""
    reader = _reader(bag_dir)
    try:
        wanted = None if topics is None else set(topics)
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        for conn, t_ns, data in _wrap_iter(bag_dir, reader.messages(connections=conns)):
            yield conn.topic, conn.msgtype, int(t_ns), bytes(data)
    finally:
        reader.close()


def read_messages(bag_dir, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, int, Any]]:
    """``(topic, t_ns, msg)`` with ``msg`` deserialised to a rosbags message type."""
    ts = typestore()
    for topic, msgtype, t_ns, data in read_raw(bag_dir, topics):
        yield topic, t_ns, ts.deserialize_cdr(data, msgtype)


def read_payloads(bag_dir, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[int, str, Any]]:
    """``(t_ns, topic, payload)`` in the sim-event form of io/messages.py.

    ``t_ns`` is the message's ``header.stamp`` where it has one (the measurement time), the
    ``stamp_ns`` of a JSON String payload that carries one (``/scanner/info``), else the bag
    timestamp.  ``/diagnostics`` and types without a payload form are skipped.
    """
    ts = typestore()
    for topic, msgtype, t_ns, data in read_raw(bag_dir, topics):
        if msgtype == M.DIAGNOSTICS:
            continue
        msg = ts.deserialize_cdr(data, msgtype)
        try:
            payload = M.payload_from_msg(msgtype, msg, topic=topic)
        except InputError:
            continue
        stamp = M.header_stamp_ns(msg)
        if stamp is None and isinstance(payload, dict) and isinstance(payload.get('stamp_ns'),
                                                                      int):
            stamp = payload['stamp_ns']
        yield (t_ns if stamp is None else stamp), topic, payload


def read_raw_mcap(bag_dir, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, int, bytes]]:
    """``(topic, log_time_ns, cdr_bytes)`` read with the ``mcap`` reader (no rosbags)."""
    from mcap.reader import make_reader

    for mcap_path in mcap_files(bag_dir):
        with open(mcap_path, 'rb') as f:
            reader = make_reader(f)
            it = reader.iter_messages(topics=None if topics is None else list(topics),
                                      log_time_order=True)
            for _schema, channel, message in _wrap_iter(mcap_path, it):
                yield channel.topic, int(message.log_time), bytes(message.data)


def read_messages_mcap(bag_dir, topics: Iterable[str] | None = None
                       ) -> Iterator[tuple[str, int, Any]]:
    """``(topic, log_time_ns, msg)`` decoded by ``mcap-ros2-support`` (dynamic types)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    for mcap_path in mcap_files(bag_dir):
        with open(mcap_path, 'rb') as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            it = reader.iter_decoded_messages(
                topics=None if topics is None else list(topics), log_time_order=True)
            for _schema, channel, message, decoded in _wrap_iter(mcap_path, it):
                yield channel.topic, int(message.log_time), decoded


def mcap_files(bag_dir) -> list[Path]:
    """The .mcap files of a bag directory, in metadata order."""
    path = Path(bag_dir)
    if path.is_file() and path.suffix == '.mcap':
        return [path]
    meta = _metadata(path)
    files = [path / f for f in meta.get('relative_file_paths') or []]
    if not files or not all(f.exists() for f in files):
        raise FileFormatError(path, 'metadata.yaml lists storage files that do not exist',
                              'relative_file_paths')
    return files


def _metadata(path: Path) -> dict:
    from lsmetro_ros.io.fileio import load_yaml

    if not path.exists():
        raise FileFormatError(path, 'no such bag directory')
    meta = load_yaml(path / 'metadata.yaml') if path.is_dir() else None
    info = (meta or {}).get('rosbag2_bagfile_information') if isinstance(meta, dict) else None
    if not isinstance(info, dict):
        raise FileFormatError(path / 'metadata.yaml', 'expected a rosbag2 metadata file',
                              'rosbag2_bagfile_information')
    return info


def bag_info(bag_dir) -> dict[str, Any]:
    """Topics (type, count), message count, start, end and duration (ns) of a bag.

    The counts are read from the MCAP summary (rosbags reader) and checked against
    metadata.yaml; a missing, unclosed or inconsistent bag raises :class:`FileFormatError`.
    """
    path = Path(bag_dir)
    reader = _reader(path)
    try:
        topics = {name: {'type': t.msgtype, 'count': int(t.msgcount)}
                  for name, t in sorted(reader.topics.items())}
        info = {
            'path': str(path),
            'storage': 'mcap' if any(f.suffix == '.mcap' for f in mcap_files(path)) else '?',
            'message_count': int(reader.message_count),
            'start_ns': int(reader.start_time) if reader.message_count else 0,
            # rosbags' end_time is one past the latest message
            'end_ns': int(reader.end_time) - 1 if reader.message_count else 0,
            'duration_ns': int(reader.end_time) - 1 - int(reader.start_time)
            if reader.message_count else 0,
            'topics': topics,
        }
    finally:
        reader.close()
    # the summary of each storage file must agree with metadata.yaml (catches a rewritten file)
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    n = 0
    for f in mcap_files(path):
        try:
            with open(f, 'rb') as fh:
                summary = make_reader(fh).get_summary()
        except (McapError, OSError, ValueError, EOFError) as e:
            raise FileFormatError(f, f'MCAP file is truncated or corrupt: {e}') from None
        if summary is None or summary.statistics is None:
            raise FileFormatError(f, 'MCAP file has no summary (recording not closed?)')
        n += summary.statistics.message_count
    if n != info['message_count']:
        raise FileFormatError(path, f'metadata.yaml counts {info["message_count"]} messages, '
                              f'the MCAP summary {n}', 'message_count')
    return info


def format_info(info: dict[str, Any]) -> str:
    """The human-readable text of :func:`bag_info` (``lsmetro bag info``)."""
    lines = [
        f'bag:       {info["path"]} (rosbag2, storage {info["storage"]})',
        f'duration:  {info["duration_ns"] / 1e9:.3f} s',
        f'start:     {info["start_ns"] / 1e9:.3f} s',
        f'end:       {info["end_ns"] / 1e9:.3f} s',
        f'messages:  {info["message_count"]}',
        'topics:',
    ]
    width = max([len(t) for t in info['topics']] + [5])
    for name, t in info['topics'].items():
        lines.append(f'  {name:<{width}}  {t["count"]:>7}  {t["type"]}')
    return '\n'.join(lines)
