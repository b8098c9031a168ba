"""rosbag2 directories with MCAP storage: written so that a crash loses at most a second, read
so that a damaged file gives back every whole message before the damage, CRCs checked.

A bag is a directory with ``metadata.yaml`` and one ``.mcap`` file (rosbag2 format version 9,
storage plugin MCAP, profile ``ros2``), so that ``ros2 bag``, ``rosbags`` and ``mcap`` +
``mcap-ros2-support`` all open it.  Message definitions come from the rosbags ``ros2_kilted``
type store, which matches the Kilted wheels' CDR layout byte for byte (a test checks it
against rclpy).  docs/bags.md describes the crash safety, the recovery and the CRC policy.

Writing (:class:`BagWriter`) uses the ``mcap`` library's writer with its chunk CRCs, summary
CRC and data-section CRC on.  A chunk is closed and written when it fills (``chunk_size``) or
when its first message is older than half of ``flush_period_s`` (checked at every write and by
the recorder's timer, :meth:`BagWriter.flush_due`), and the file is fsynced at the same
cadence: a SIGKILL, an OOM kill or a power cut loses at most the last ``flush_period_s`` of
messages.  metadata.yaml and the MCAP summary are written at close.

Reading goes through :class:`Bag` (the one read path of the package)::

    for topic, t_ns, msg in read_messages(bag_dir, topics=['/tracker/measurements']):
        ...                                  # msg: a rosbags message (same attributes as rclpy)
    for t_ns, topic, payload in read_payloads(bag_dir):
        ...                                  # payload: the sim-event form (io/messages.py)

A complete file is read through its summary (chunk index, statistics; summary CRC checked); a
file without a valid summary (a recording that was killed, a cut copy) is scanned record by
record up to the first damaged or missing byte, and one warning line says what was recovered
(``recovered N messages up to t = ... s; the file ends early at byte B``).  Every chunk's CRC
is checked before any of its messages is used: a mismatch is a :class:`ChunkDamaged` error
naming the chunk.  Bag timestamps are integer nanoseconds (sim time for simulated bags).

The reader is our own record loop over the ``mcap`` library's record classes, not its
``SeekingReader`` (which needs the summary) or ``StreamReader`` (which stops at the first bad
record without saying where, and whose CRC error does not name the chunk).
"""
from __future__ import annotations

import heapq
import io
import os
import struct
import sys
import time
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lsmetro_ros.errors import FileFormatError, InputError
from lsmetro_ros.io import messages as M

BAG_VERSION = 9
#: a chunk is closed when its uncompressed records pass this size (the mcap library default)
DEFAULT_CHUNK_SIZE = 1024 * 1024
#: at most this much of a recording (s, wall time) is lost when the writer dies
DEFAULT_FLUSH_PERIOD_S = 1.0
MAGIC = b'\x89MCAP0\r\n'
_FOOTER_LEN = 9 + 20          # opcode, length, summary_start, summary_offset_start, crc
_OP_NAMES = {1: 'header', 2: 'footer', 3: 'schema', 4: 'channel', 5: 'message', 6: 'chunk',
             7: 'message index', 8: 'chunk index', 9: 'attachment', 10: 'attachment index',
             11: 'statistics', 12: 'metadata', 13: 'metadata index', 14: 'summary offset',
             15: 'data end'}


def typestore():
    """The rosbags type store of ROS 2 Kilted (cached)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_KILTED)
    return _TYPESTORE


_TYPESTORE = None


def _yaml_text(data) -> str:
    import yaml

    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


class BagWriter:
    """Write a rosbag2 directory with MCAP storage from serialised CDR bytes.

    Use as a context manager (``close`` on exit writes the MCAP summary and metadata.yaml;
    an exception inside the block still closes the MCAP file so that what was written is
    kept, but writes no metadata.yaml: every reader then says the bag was not closed, and a
    failed command leaves nothing that looks like a valid result)::

        with BagWriter(bag_dir) as w:
            w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
            w.write_raw('/clock', t_ns, cdr_bytes)

    ``bag_dir`` must not exist (a bag is never overwritten).  ``compression='zstd'``
    compresses the MCAP chunks (storage-level, as ``ros2 bag record
    --storage-preset-profile zstd_fast``; every MCAP reader decompresses it transparently);
    ``'none'`` writes them plain.  ``flush_period_s`` bounds what a crash loses (module
    docstring); call :meth:`flush_due` from a timer every :attr:`timer_period_s` when messages
    may stop arriving for a while (the recorder does).
    """

    def __init__(self, bag_dir, *, compression: str = 'none',
                 custom_data: dict[str, str] | None = None,
                 flush_period_s: float = DEFAULT_FLUSH_PERIOD_S,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, storage_name: str | None = None):
        self.path = Path(bag_dir)
        if compression not in ('none', 'zstd'):
            raise InputError('compression', "'none' or 'zstd'", repr(compression))
        if not float(flush_period_s) > 0:
            raise InputError('flush_period_s', 'a period > 0 s', flush_period_s)
        if int(chunk_size) < 1:
            raise InputError('chunk_size', 'a size >= 1 byte', chunk_size)
        self.compression = compression
        self.flush_period_s = float(flush_period_s)
        self.chunk_size = int(chunk_size)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.mcap_path = self.path / (storage_name or f'{self.path.name}.mcap')
        self._topics: dict[str, tuple[int, str, list]] = {}   # topic -> channel, type, qos
        self._schemas: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self._open = False
        self._file = self._mcap = None
        self._pending_since: float | None = None    # first message of the open chunk
        self._unsynced_since: float | None = None   # first message not yet fsynced
        self.chunks_written = 0

    @property
    def timer_period_s(self) -> float:
        """How often :meth:`flush_due` should run when messages may pause."""
        return self.flush_period_s / 4

    def open(self) -> BagWriter:
        """Create the directory and the MCAP file (the directory must not exist)."""
        from mcap import __version__ as mcap_version
        from mcap.writer import CompressionType, Writer

        if self.path.exists():
            raise FileFormatError(self.path, 'exists already, not overwriting')
        try:
            self.path.mkdir(mode=0o755, parents=True)
            self._file = open(self.mcap_path, 'xb')  # closed in close()
        except FileExistsError:
            raise FileFormatError(self.path, 'exists already, not overwriting') from None
        except OSError as e:
            raise FileFormatError(self.path, f'cannot create the bag: {e.strerror}') from None
        self._mcap = Writer(self._file, chunk_size=self.chunk_size,
                            compression=(CompressionType.ZSTD if self.compression == 'zstd'
                                         else CompressionType.NONE),
                            enable_crcs=True, enable_data_crcs=True)
        # the mcap Writer closes chunks only by size; flush_due closes them by age too, with
        # the writer's own chunk finaliser (no public name for it in mcap 1.x)
        self._finalize_chunk = getattr(self._mcap, '_Writer__finalize_chunk', None)
        if self._finalize_chunk is None:
            raise FileFormatError(self.path, f'mcap {mcap_version}: its Writer has no chunk '
                                  'finaliser; lsmetro_ros needs mcap 1.x')
        from lsmetro_ros import __version__ as ours

        self._mcap.start(profile='ros2', library=f'lsmetro_ros {ours}; mcap-python '
                                                 f'{mcap_version}')
        self._open = True
        self._sync(time.monotonic(), fsync=True)
        _fsync_dir(self.path)
        _fsync_dir(self.path.parent)
        return self

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, exc_type, *exc) -> None:
        self.close(complete=exc_type is None)

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message type of the topics added so far."""
        return {t: v[1] for t, v in self._topics.items()}

    def add_topic(self, topic: str, msgtype: str, *, offered_qos: list[dict] | None = None
                  ) -> None:
        """Register ``topic`` with ``msgtype`` (``'pkg/msg/Name'``); once per topic.

        ``offered_qos``: the publishers' QoS profiles in rosbag2's ``offered_qos_profiles``
        form (:func:`qos_profile_dict`); written into the MCAP channel and metadata.yaml, so
        that a replay offers the same durability.
        """
        if topic in self._topics:
            if self._topics[topic][1] != msgtype:
                raise InputError(f'topic {topic}', f'type {self._topics[topic][1]}', msgtype)
            return
        if not self._open:
            raise InputError('bag', 'an open BagWriter', 'a closed one')
        ts = typestore()
        if msgtype not in ts.fielddefs:
            raise InputError(f'type of {topic}', 'a ROS 2 Kilted message type', msgtype)
        if msgtype not in self._schemas:
            text, _ = ts.generate_msgdef(msgtype, ros_version=2)
            self._schemas[msgtype] = self._mcap.register_schema(msgtype, 'ros2msg',
                                                                text.encode())
        qos = list(offered_qos or [])
        cid = self._mcap.register_channel(
            topic, 'cdr', self._schemas[msgtype],
            {'offered_qos_profiles': _yaml_text(qos).strip() if qos else '[]'})
        self._topics[topic] = (cid, msgtype, qos)
        self.counts[topic] = 0

    def write_raw(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        """Append one serialised (CDR) message of a registered ``topic`` at ``t_ns``."""
        entry = self._topics.get(topic)
        if entry is None:
            raise InputError('topic', 'a topic registered with add_topic', topic)
        t_ns = int(t_ns)
        if not self._open:
            raise InputError('bag', 'an open BagWriter', 'a closed one')
        now = time.monotonic()
        before = self._file.tell()
        self._mcap.add_message(entry[0], log_time=t_ns, data=bytes(data), publish_time=t_ns,
                               sequence=self.counts[topic])
        self.counts[topic] += 1
        self.start_ns = t_ns if self.start_ns is None else min(self.start_ns, t_ns)
        self.end_ns = t_ns if self.end_ns is None else max(self.end_ns, t_ns)
        if self._pending_since is None:
            self._pending_since = now
        if self._file.tell() != before:     # the chunk filled up and was written
            self._chunk_written(now)
        self.flush_due(now)

    def write_msg(self, topic: str, t_ns: int, msg) -> None:
        """Serialise a rosbags message with the Kilted type store and append it."""
        self.write_raw(topic, t_ns, typestore().serialize_cdr(msg, self._topics[topic][1]))

    def _chunk_written(self, now: float) -> None:
        self.chunks_written += 1
        if self._unsynced_since is None:
            self._unsynced_since = self._pending_since
        self._pending_since = None
        self._sync(now, fsync=False)

    def _sync(self, now: float, *, fsync: bool) -> None:
        self._file.flush()                  # to the OS: survives SIGKILL and OOM kills
        if fsync:                           # to the disk: survives a power cut
            os.fsync(self._file.fileno())
            self._unsynced_since = None

    def flush_due(self, now: float | None = None) -> None:
        """Close the open chunk when its first message is older than ``flush_period_s / 2``
        and fsync what is older than that (a message is on disk ``flush_period_s / 2 +
        timer_period_s`` after it arrived at the latest)."""
        if not self._open:
            return
        now = time.monotonic() if now is None else now
        half = self.flush_period_s / 2
        if self._pending_since is not None and now - self._pending_since >= half:
            self._finalize_chunk()
            self._chunk_written(now)
        if self._unsynced_since is not None and now - self._unsynced_since >= half:
            self._sync(now, fsync=True)

    def metadata(self) -> dict[str, Any]:
        """The rosbag2 ``metadata.yaml`` content of what was written so far."""
        start = self.start_ns or 0
        duration = (self.end_ns - start) if self.end_ns is not None else 0
        n = sum(self.counts.values())
        ts = typestore()
        return {'rosbag2_bagfile_information': {
            'version': BAG_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': n,
            'topics_with_message_count': [
                {'topic_metadata': {'name': topic, 'type': msgtype,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': qos,
                                    'type_description_hash': ts.hash_rihs01(msgtype)},
                 'message_count': self.counts[topic]}
                for topic, (_cid, msgtype, qos) in self._topics.items()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.mcap_path.name],
            'files': [{'path': self.mcap_path.name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': n}],
            'custom_data': self.custom_data or None,
            'ros_distro': os.environ.get('ROS_DISTRO') or 'kilted',
        }}

    def close(self, *, complete: bool = True) -> None:
        """Write the MCAP summary and metadata.yaml (idempotent); ``complete=False``: the
        summary only (the bag reads as not closed)."""
        if not self._open:
            return
        self._open = False
        from lsmetro_ros.io.fileio import atomic_write_text

        meta = self.metadata()
        info = meta['rosbag2_bagfile_information']
        try:
            # rosbag2's own MCAP plugin stores the metadata in the file as well
            self._mcap.add_metadata('rosbag2', {'serialized_metadata': _yaml_text(info),
                                                'ROS_DISTRO': info['ros_distro']})
            self._mcap.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()
        if complete:
            atomic_write_text(self.path / 'metadata.yaml', _yaml_text(meta))
        _fsync_dir(self.path)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def qos_profile_dict(*, history: str, depth: int, reliability: str, durability: str,
                     deadline_ns: int = 0, lifespan_ns: int = 0, liveliness: str = 'automatic',
                     liveliness_lease_duration_ns: int = 0,
                     avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """One QoS profile in rosbag2's ``offered_qos_profiles`` (metadata version 9) form."""
    def t(ns):
        ns = max(0, int(ns))
        return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}

    return {'history': history, 'depth': int(depth), 'reliability': reliability,
            'durability': durability, 'deadline': t(deadline_ns), 'lifespan': t(lifespan_ns),
            'liveliness': liveliness, 'liveliness_lease_duration': t(
                liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions)}


# --- reading ------------------------------------------------------------------------------

class ChunkDamaged(FileFormatError):
    """A chunk whose bytes are not what was written (CRC mismatch, undecodable): names it."""


@dataclass
class _ChunkRef:
    index: int                       # 0-based, in file order
    offset: int                      # byte offset of the chunk record
    length: int | None               # record length with opcode and length field
    start_ns: int
    end_ns: int
    channels: frozenset[int] | None  # from the message indexes (None: unknown)
    messages: int = 0

    def describe(self) -> str:
        return (f'chunk {self.index} at byte {self.offset} (bag time {self.start_ns / 1e9:.3f}'
                f'..{self.end_ns / 1e9:.3f} s)')


@dataclass
class _McapContents:
    path: Path
    size: int
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)
    chunks: list[_ChunkRef] = field(default_factory=list)
    loose: list[Any] = field(default_factory=list)    # messages outside chunks
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    readable_end: int = 0            # first byte that was not read
    damage: str | None = None        # why the file is not complete (None: it is)
    data_crc: str = 'absent'         # 'ok', 'absent' (not written or not reached)
    crc_chunks: int = 0              # chunks that carry a CRC
    bad_chunks: list[str] = field(default_factory=list)
    from_summary: bool = False

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def _add_message(self, channel_id: int, t_ns: int) -> None:
        self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
        self.start_ns = t_ns if self.start_ns is None else min(self.start_ns, t_ns)
        self.end_ns = t_ns if self.end_ns is None else max(self.end_ns, t_ns)


def _parse(cls, body: bytes, *args):
    from mcap.data_stream import ReadDataStream

    return cls.read(ReadDataStream(io.BytesIO(body)), *args)


def _add_definition(c: _McapContents, op: int, body: bytes) -> None:
    """A Schema (op 3) or Channel (op 4) record into ``c``: the summary and the record scan
    read them alike."""
    from mcap.records import Channel, Schema

    if op == 3:
        s = _parse(Schema, body)
        c.schemas[s.id] = s
    else:
        ch = _parse(Channel, body)
        c.channels[ch.id] = ch


def _decode_chunk(path: Path, ref: _ChunkRef, body: bytes) -> tuple[list, bool, Any]:
    """(records, has a CRC, the Chunk) of a chunk record's body, after its CRC check;
    :class:`ChunkDamaged` naming the chunk when the bytes are not what was written."""
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk

    def bad(problem):
        return ChunkDamaged(path, f'{ref.describe()}: {problem}; none of its messages is '
                                  f'used (`lsmetro bag recover` keeps the other chunks)')

    try:
        chunk = _parse(Chunk, body)
    except Exception as e:  # noqa: BLE001 (any parse failure of damaged bytes)
        raise bad(f'unreadable chunk header ({type(e).__name__})') from None
    try:
        if chunk.compression == 'zstd':
            import zstandard

            raw = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == 'lz4':
            import lz4.frame

            raw = lz4.frame.decompress(chunk.data)
        elif chunk.compression == '':
            raw = chunk.data
        else:
            raise bad(f'unknown compression {chunk.compression!r}')
    except ChunkDamaged:
        raise
    except Exception as e:  # noqa: BLE001
        raise bad(f'cannot decompress ({e})') from None
    if len(raw) != chunk.uncompressed_size:
        raise bad(f'{len(raw)} bytes uncompressed, the header says {chunk.uncompressed_size}')
    if chunk.uncompressed_crc:
        crc = zlib.crc32(raw)
        if crc != chunk.uncompressed_crc:
            raise bad(f'CRC mismatch (stored {chunk.uncompressed_crc:08x}, computed {crc:08x})')
    try:
        records = breakup_chunk(Chunk(compression='', data=raw, message_start_time=0,
                                      message_end_time=0, uncompressed_crc=0,
                                      uncompressed_size=len(raw)))
    except Exception as e:  # noqa: BLE001
        raise bad(f'unreadable records ({type(e).__name__})') from None
    return records, bool(chunk.uncompressed_crc), chunk


def _read_summary(f, path: Path, size: int) -> tuple[_McapContents | None, str | None]:
    """The contents from a complete file's summary, or (None, why there is no usable one)."""
    from mcap.records import ChunkIndex, Statistics

    if size < 8 + _FOOTER_LEN + 8:
        return None, None
    f.seek(size - 8)
    if f.read(8) != MAGIC:
        return None, None                        # not closed, or cut
    f.seek(size - 8 - _FOOTER_LEN)
    rec = f.read(_FOOTER_LEN)
    op, ln = struct.unpack_from('<BQ', rec)
    if op != 2 or ln != 20:
        return None, 'its footer is damaged'
    summary_start, _offsets, crc = struct.unpack_from('<QQI', rec, 9)
    footer_start = size - 8 - _FOOTER_LEN
    if summary_start == 0:
        return None, 'it has no summary section'
    if not 8 <= summary_start <= footer_start:
        return None, 'its footer is damaged'
    f.seek(summary_start)
    data = f.read(footer_start - summary_start)
    if crc and zlib.crc32(rec[:25], zlib.crc32(data)) != crc:
        return None, 'its summary CRC does not match'
    c = _McapContents(path=path, size=size, readable_end=size, from_summary=True)
    stats = None
    pos = 0
    try:
        while pos < len(data):
            op, ln = struct.unpack_from('<BQ', data, pos)
            body = data[pos + 9:pos + 9 + ln]
            if op in (3, 4):
                _add_definition(c, op, body)
            elif op == 11:
                stats = _parse(Statistics, body)
            elif op == 8:
                ci = _parse(ChunkIndex, body)
                c.chunks.append(_ChunkRef(
                    index=len(c.chunks), offset=ci.chunk_start_offset, length=ci.chunk_length,
                    start_ns=ci.message_start_time, end_ns=ci.message_end_time,
                    channels=frozenset(ci.message_index_offsets) or None))
            pos += 9 + ln
    except Exception:  # noqa: BLE001 (a summary that passed no CRC)
        return None, 'its summary is unreadable'
    if stats is None or (stats.message_count and not c.chunks):
        return None, None                        # no statistics / unchunked: scan instead
    c.counts = {int(k): int(v) for k, v in stats.channel_message_counts.items() if v}
    if stats.message_count:
        c.start_ns, c.end_ns = int(stats.message_start_time), int(stats.message_end_time)
    if sum(c.counts.values()) != stats.message_count:
        return None, 'its statistics do not add up'
    return c, None


def _scan_records(f, path: Path, size: int, *, note: str | None, skip_bad: bool
                  ) -> _McapContents:
    """Every record from the start up to the data end (or the first damaged byte)."""
    from mcap.records import Channel, DataEnd, Message, Schema

    c = _McapContents(path=path, size=size)
    f.seek(8)
    pos = 8
    data_end = False
    crc = zlib.crc32(MAGIC)
    while True:
        hdr = f.read(9)
        if len(hdr) < 9:
            c.damage = f'the file ends early at byte {pos}'
            break
        op, ln = struct.unpack('<BQ', hdr)
        if op == 0 or 0x10 <= op < 0x80:
            c.damage = (f'the file ends early at byte {pos} (unreadable record, opcode '
                        f'0x{op:02x}, {size - pos} bytes after it)')
            break
        if pos + 9 + ln > size:
            what = _OP_NAMES.get(op, f'opcode 0x{op:02x}')
            c.damage = (f'the file ends early at byte {pos} (a {what} record of {ln} bytes '
                        f'is cut at byte {size})')
            break
        body = f.read(ln)
        if op == 15:                              # data end: the data section is whole
            stored = _parse(DataEnd, body).data_section_crc
            if stored and stored != crc:
                problem = (f'data-section CRC mismatch (stored {stored:08x}, computed '
                           f'{crc:08x}): the damage is outside the chunks\' payloads, whose '
                           'CRCs all match (a chunk header, a message index or a metadata '
                           'record)')
                if not skip_bad:
                    raise FileFormatError(path, problem)
                c.bad_chunks.append(problem)
            elif stored:
                c.data_crc = 'ok'
            pos += 9 + ln
            data_end = True
            break
        crc = zlib.crc32(body, zlib.crc32(hdr, crc))
        if op in (3, 4):
            _add_definition(c, op, body)
        elif op == 5:
            m = _parse(Message, body, ln)
            c.loose.append(m)
            c._add_message(m.channel_id, m.log_time)
        elif op == 6:
            ref = _ChunkRef(index=len(c.chunks) + len(c.bad_chunks), offset=pos, length=9 + ln,
                            start_ns=0, end_ns=0, channels=None)
            try:
                ref.start_ns, ref.end_ns = struct.unpack_from('<QQ', body)
            except struct.error:
                pass
            try:
                records, has_crc, _chunk = _decode_chunk(path, ref, body)
            except ChunkDamaged as e:
                if not skip_bad:
                    raise
                c.bad_chunks.append(e.problem)
                pos += 9 + ln
                continue
            c.crc_chunks += has_crc
            chans, t0, t1 = set(), None, None
            for r in records:
                if isinstance(r, Message):
                    chans.add(r.channel_id)
                    c._add_message(r.channel_id, r.log_time)
                    ref.messages += 1
                    t0 = r.log_time if t0 is None else min(t0, r.log_time)
                    t1 = r.log_time if t1 is None else max(t1, r.log_time)
                elif isinstance(r, Schema):
                    c.schemas[r.id] = r
                elif isinstance(r, Channel):
                    c.channels[r.id] = r
            if t0 is not None:            # the real time range (the header has no CRC)
                ref.start_ns, ref.end_ns = t0, t1
            ref.channels = frozenset(chans)
            c.chunks.append(ref)
        pos += 9 + ln
    c.readable_end = pos
    if data_end and note is not None:
        c.damage = f'the data section is whole but {note}'
    elif data_end and not _summary_follows(f, size):
        c.damage = f'the data section is whole but its summary (from byte {pos}) is cut'
    return c


def _summary_follows(f, size: int) -> bool:
    f.seek(size - 8)
    return f.read(8) == MAGIC


def _scan_file(path: Path, *, verify: bool, skip_bad: bool = False) -> _McapContents:
    try:
        f = open(path, 'rb')
    except OSError as e:
        raise FileFormatError(path, f'cannot read: {e.strerror}') from None
    with f:
        size = os.fstat(f.fileno()).st_size
        head = f.read(8)
        if size == 0:
            raise FileFormatError(path, 'the MCAP file is empty (0 bytes): the recording '
                                  'wrote nothing before it stopped')
        if head != MAGIC[:len(head)] or len(head) < 8:
            if head == MAGIC[:len(head)]:
                raise FileFormatError(path, f'the MCAP file ends early at byte {size} '
                                      '(inside its magic): no message to recover')
            raise FileFormatError(path, 'not an MCAP file (bad magic)')
        note = None
        if not verify:
            c, note = _read_summary(f, path, size)
            if c is not None:
                return c
        c = _scan_records(f, path, size, note=note, skip_bad=skip_bad)
        if verify and c.damage is None and c.readable_end < size:
            s, note = _read_summary(f, path, size)
            if s is None:
                c.damage = f'the data section is whole but {note or "its summary is missing"}'
            elif s.counts != c.counts:
                raise FileFormatError(path, f'the MCAP summary counts {s.message_count} '
                                      f'messages, its chunks hold {c.message_count}')
        return c


_WARNED: set = set()


def _stderr_warning(line: str) -> None:
    print(f'warning: {line}', file=sys.stderr, flush=True)


class Bag:
    """A bag directory opened for reading (the package's one read path).

    ``Bag(bag_dir)`` reads a complete file's summary only; ``verify=True`` reads every record
    (every chunk's CRC, the data-section CRC, the summary against the chunks).  A damaged or
    unclosed file is scanned up to the damage and :attr:`recovery` says what was recovered;
    ``on_warning`` (default: a ``warning:`` line on stderr, once per file and process) gets
    that line.  ``skip_bad_chunks`` (``bag recover``) leaves chunks with a CRC mismatch out,
    listed in :attr:`bad_chunks`, instead of raising :class:`ChunkDamaged`.
    """

    def __init__(self, bag_dir, *, verify: bool = False, skip_bad_chunks: bool = False,
                 on_warning: Callable[[str], None] | None = None):
        self.path = Path(bag_dir)
        self.meta, self.files = _bag_files(self.path)
        self.contents = [_scan_file(f, verify=verify, skip_bad=skip_bad_chunks)
                         for f in self.files]
        self.bad_chunks = [b for c in self.contents for b in c.bad_chunks]
        self.recovery = self._recovery_line()
        if self.recovery is not None and self.message_count == 0:
            raise FileFormatError(self.path, 'truncated or corrupt, no whole message before the '
                                  'damage: ' + self.recovery.split('; ', 1)[1])
        if self.recovery is not None:
            key = tuple((str(f.resolve()), f.stat().st_size, f.stat().st_mtime_ns)
                        for f in self.files)
            if on_warning is not None:
                on_warning(self.recovery)
            elif key not in _WARNED:
                _WARNED.add(key)
                _stderr_warning(self.recovery)
        elif self.meta is not None:
            n_meta = int(self.meta.get('message_count') or 0)
            if n_meta != self.message_count:
                raise FileFormatError(self.path, f'metadata.yaml counts {n_meta} messages, '
                                      f'the MCAP summary {self.message_count}',
                                      'message_count')

    def _recovery_line(self) -> str | None:
        parts = []
        if self.meta is None:
            parts.append('no metadata.yaml (the recording was not closed)')
        for c in self.contents:
            if c.damage:
                parts.append(c.damage if len(self.contents) == 1 else f'{c.path.name}: '
                             f'{c.damage}')
        if self.bad_chunks:
            parts.append('damaged, left out: ' + '; '.join(self.bad_chunks))
        if not parts:
            return None
        end = self.end_ns
        up_to = f' up to t = {end / 1e9:.3f} s' if end is not None else ''
        return f'{self.path}: recovered {self.message_count} messages{up_to}; ' + '; '.join(
            parts)

    @property
    def damaged(self) -> bool:
        """True when the bag needed recovery to be read."""
        return self.recovery is not None

    @property
    def message_count(self) -> int:
        """Messages in all files."""
        return sum(c.message_count for c in self.contents)

    @property
    def start_ns(self) -> int | None:
        """Earliest message time (ns), None for an empty bag."""
        vals = [c.start_ns for c in self.contents if c.start_ns is not None]
        return min(vals) if vals else None

    @property
    def end_ns(self) -> int | None:
        """Latest message time (ns), None for an empty bag."""
        vals = [c.end_ns for c in self.contents if c.end_ns is not None]
        return max(vals) if vals else None

    def _channels(self):
        """(file index, channel id, topic, msgtype, channel) of every channel."""
        for k, c in enumerate(self.contents):
            for cid, ch in sorted(c.channels.items()):
                schema = c.schemas.get(ch.schema_id)
                yield k, cid, ch.topic, (schema.name if schema is not None else ''), ch

    @property
    def topics(self) -> dict[str, dict[str, Any]]:
        """Topic -> ``{'type', 'count'}`` (sorted by topic)."""
        out: dict[str, dict[str, Any]] = {}
        for k, cid, topic, msgtype, _ch in self._channels():
            t = out.setdefault(topic, {'type': msgtype, 'count': 0})
            t['count'] += self.contents[k].counts.get(cid, 0)
        return dict(sorted(out.items()))

    def offered_qos(self, topic: str) -> list[dict[str, Any]]:
        """The recorded publishers' QoS profiles of ``topic`` (rosbag2 form; [] unknown)."""
        import yaml

        for _k, _cid, t, _ty, ch in self._channels():
            if t == topic and ch.metadata.get('offered_qos_profiles'):
                try:
                    got = yaml.safe_load(ch.metadata['offered_qos_profiles'])
                except yaml.YAMLError:
                    got = None
                if isinstance(got, list) and got:
                    return got
        for t in (self.meta or {}).get('topics_with_message_count') or []:
            tm = t.get('topic_metadata') or {}
            if tm.get('name') == topic and isinstance(tm.get('offered_qos_profiles'), list):
                return tm['offered_qos_profiles']
        return []

    def messages(self, topics: Iterable[str] | None = None, *, with_times: bool = False
                 ) -> Iterator[tuple]:
        """``(topic, msgtype, log_time_ns, cdr_bytes)`` in log-time order (``with_times``:
        ``+ (publish_time_ns, sequence)``)."""
        wanted = None if topics is None else set(topics)
        for k, c in enumerate(self.contents):
            chans = {cid: (topic, msgtype) for kk, cid, topic, msgtype, _ in self._channels()
                     if kk == k and (wanted is None or topic in wanted)}
            if not chans:
                continue
            for m in _merged(c, set(chans)):
                topic, msgtype = chans[m.channel_id]
                if with_times:
                    yield topic, msgtype, int(m.log_time), m.data, int(m.publish_time), int(
                        m.sequence)
                else:
                    yield topic, msgtype, int(m.log_time), m.data


def _merged(c: _McapContents, wanted: set[int]) -> Iterator[Any]:
    """The wanted channels' messages of a file in log-time order: chunks by start time into
    one heap; a message is yielded once no chunk still to be read can hold an earlier one."""
    from mcap.records import Message

    chunks = sorted((r for r in c.chunks if r.channels is None or r.channels & wanted),
                    key=lambda r: (r.start_ns, r.offset))
    heap: list = []
    seq = 0
    for m in c.loose:
        if m.channel_id in wanted:
            heap.append((m.log_time, seq, m))
            seq += 1
    heapq.heapify(heap)
    got: dict[int, int] = {}
    with open(c.path, 'rb') as f:
        for ref in chunks:
            while heap and heap[0][0] < ref.start_ns:
                yield heapq.heappop(heap)[2]
            f.seek(ref.offset)
            hdr = f.read(9)
            if len(hdr) < 9:
                raise ChunkDamaged(c.path, f'{ref.describe()}: beyond the end of the file')
            op, ln = struct.unpack('<BQ', hdr)
            if op != 6 or (ref.length is not None and 9 + ln != ref.length):
                raise ChunkDamaged(c.path, f'{ref.describe()}: the chunk index points at no '
                                   'chunk of that length (index or chunk header damaged)')
            records, _crc, _ = _decode_chunk(c.path, ref, f.read(ln))
            for r in records:
                if isinstance(r, Message):
                    if not ref.start_ns <= r.log_time <= ref.end_ns:
                        raise ChunkDamaged(c.path, f'{ref.describe()}: a message at '
                                           f'{r.log_time / 1e9:.3f} s lies outside the '
                                           'chunk\'s time range (index damaged)')
                    if r.channel_id in wanted:
                        got[r.channel_id] = got.get(r.channel_id, 0) + 1
                        heapq.heappush(heap, (r.log_time, seq, r))
                        seq += 1
    while heap:
        yield heapq.heappop(heap)[2]
    for cid in wanted:
        if got.get(cid, 0) + sum(m.channel_id == cid for m in c.loose) != c.counts.get(cid, 0):
            raise FileFormatError(c.path, f'channel {cid}: the summary counts '
                                  f'{c.counts.get(cid, 0)} messages, the chunks hold '
                                  f'{got.get(cid, 0)}')


def _bag_files(path: Path) -> tuple[dict | None, list[Path]]:
    """(metadata.yaml's rosbag2_bagfile_information or None, the .mcap files)."""
    if path.is_file() and path.suffix == '.mcap':
        return None, [path]
    if not path.exists():
        raise FileFormatError(path, 'no such bag directory')
    if not path.is_dir():
        raise FileFormatError(path, 'not a bag directory or .mcap file')
    if not (path / 'metadata.yaml').exists():
        found = sorted(path.glob('*.mcap'))
        if len(found) == 1:
            return None, found
        raise FileFormatError(path, 'no metadata.yaml: not a rosbag2 directory' + (
            f' ({len(found)} .mcap files and no metadata.yaml to order them)' if found
            else ' (and no .mcap file)'))
    meta = _metadata(path)
    files = [path / f for f in meta.get('relative_file_paths') or []]
    missing = [f for f in files if not f.exists()]
    if not files or missing:
        raise FileFormatError(path, 'metadata.yaml lists storage files that do not exist'
                              + (f': {", ".join(f.name for f in missing)}' if missing else ''),
                              'relative_file_paths')
    if meta.get('storage_identifier') not in (None, 'mcap'):
        raise FileFormatError(path / 'metadata.yaml', f'storage {meta["storage_identifier"]!r}'
                              ': only MCAP bags are read', 'storage_identifier')
    return meta, files


def open_bag(bag_dir, **kwargs) -> Bag:
    """:class:`Bag` (keyword arguments as there)."""
    return Bag(bag_dir, **kwargs)


def read_raw(bag_dir, topics: Iterable[str] | None = None, *,
             on_warning: Callable[[str], None] | None = None
             ) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, msgtype, t_ns, cdr_bytes)`` of every message, log-time order."""
    yield from Bag(bag_dir, on_warning=on_warning).messages(topics)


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




def recover_bag(src, out, *, on_warning: Callable[[str], None] | None = None
                ) -> dict[str, Any]:
    """``lsmetro bag recover``: a complete bag at ``out`` from a damaged (or any) one.

    Every whole message before the damage is copied in log-time order into a new bag (MCAP
    with summary, chunk index, CRCs; metadata.yaml with the right counts; the recorded QoS
    and custom data kept, ``lsmetro.recovered_from`` and ``lsmetro.recovery`` added); chunks
    whose CRC fails are left out and named.  The other files of the bag directory
    (truth.yaml, ...) are copied beside it.  Written under a temporary name beside ``out``
    and renamed into place; ``out`` must not exist and must not lie inside ``src``.
    """
    import shutil

    src, out = Path(src), Path(out)
    s_res, o_res = src.resolve(), out.resolve()
    if o_res == s_res or s_res in o_res.parents:
        raise FileFormatError(out, f'--out lies inside the input bag {src}: choose a path '
                              'outside it')
    if out.exists() or out.is_symlink():
        raise FileFormatError(out, 'exists already, not overwriting')
    lines: list[str] = []
    bag = Bag(src, verify=True, skip_bad_chunks=True, on_warning=lines.append)
    tmp = out.parent / f'.{out.name}.recover-{os.getpid()}'
    if tmp.exists():
        shutil.rmtree(tmp)
    custom = dict((bag.meta or {}).get('custom_data') or {})
    custom['lsmetro.recovered_from'] = str(src)
    custom['lsmetro.recovery'] = bag.recovery or 'the input was not damaged'
    try:
        with BagWriter(tmp, compression='zstd', custom_data=custom,
                       storage_name=f'{out.name}.mcap') as w:
            for topic, t in bag.topics.items():
                w.add_topic(topic, t['type'], offered_qos=bag.offered_qos(topic))
            for topic, _ty, t_ns, data in bag.messages():
                w.write_raw(topic, t_ns, data)
        for f in sorted(src.iterdir()) if src.is_dir() else []:
            if f.name != 'metadata.yaml' and f.suffix != '.mcap' and f.is_file():
                shutil.copy2(f, tmp / f.name)
        os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for line in lines:
        if on_warning is not None:
            on_warning(line)
    check = Bag(out, verify=True)
    return {'input': str(src), 'output': str(out), 'messages': check.message_count,
            'recovery': bag.recovery, 'bad_chunks': list(bag.bad_chunks),
            'topics': check.topics}


def read_raw_mcap(bag_dir, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, int, bytes]]:
    """``(topic, log_time_ns, cdr_bytes)`` read with the ``mcap`` library's own reader (an
    independent check of :class:`Bag`; complete files only)."""
    from mcap.reader import make_reader

    for mcap_path in mcap_files(bag_dir):
        with open(mcap_path, 'rb') as f:
            reader = make_reader(f, validate_crcs=True)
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
            reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
            it = reader.iter_decoded_messages(
                topics=None if topics is None else list(topics), log_time_order=True)
            for _schema, channel, message, decoded in _wrap_iter(mcap_path, it):
                yield channel.topic, int(message.log_time), decoded


def _wrap_iter(path, gen):
    from mcap.exceptions import McapError

    try:
        yield from gen
    except (McapError, OSError, ValueError, EOFError) as e:
        raise FileFormatError(path, f'bag is truncated or corrupt: {e}') from None


def mcap_files(bag_dir) -> list[Path]:
    """The .mcap files of a bag directory, in metadata order."""
    return _bag_files(Path(bag_dir))[1]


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


def bag_info(bag_dir, *, verify: bool = True,
             on_warning: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Topics (type, count), message count, start, end and duration (ns) of a bag.

    ``verify`` (default) reads every record: each chunk's CRC, the data-section CRC and the
    summary against the chunks (a damaged chunk raises :class:`ChunkDamaged`).  A damaged or
    unclosed bag gives what was recovered, ``'recovery'`` says what (else None).
    """
    bag = Bag(bag_dir, verify=verify, on_warning=on_warning)
    n = bag.message_count
    start = bag.start_ns if n else 0
    end = bag.end_ns if n else 0
    chunks = sum(len(c.chunks) for c in bag.contents)
    return {
        'path': str(bag.path),
        'storage': 'mcap',
        'message_count': n,
        'start_ns': int(start),
        'end_ns': int(end),
        'duration_ns': int(end - start),
        'topics': bag.topics,
        'recovery': bag.recovery,
        'crc': {'chunks': chunks, 'chunks_with_crc': sum(c.crc_chunks for c in bag.contents),
                'data_section': ('ok' if all(c.data_crc == 'ok' for c in bag.contents)
                                 else 'absent')} if verify else None,
    }


def format_info(info: dict[str, Any]) -> str:
    """The human-readable text of :func:`bag_info` (``lsmetro bag info``)."""
    lines = [
        f'bag:       {info["path"]} (rosbag2, storage {info["storage"]})',
        f'duration:  {info["duration_ns"] / 1e9:.3f} s',
        f'start:     {info["start_ns"] / 1e9:.3f} s',
        f'end:       {info["end_ns"] / 1e9:.3f} s',
        f'messages:  {info["message_count"]}',
    ]
    crc = info.get('crc')
    if crc:
        lines.append(f'crc:       {crc["chunks_with_crc"]} of {crc["chunks"]} chunks carry a '
                     f'CRC (all checked), data section {crc["data_section"]}'
                     + ('' if crc['chunks_with_crc'] == crc['chunks'] else
                        ': damage in the others cannot be detected'))
    if info.get('recovery'):
        lines.append(f'damaged:   {info["recovery"]}')
    lines.append('topics:')
    width = max([len(t) for t in info['topics']] + [5])
    for name, t in info['topics'].items():
        lines.append(f'  {name:<{width}}  {t["count"]:>7}  {t["type"]}')
    return '\n'.join(lines)
