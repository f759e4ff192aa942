"""
Read rosbag2 MCAP bags (directories or bare ``.mcap`` files), including unclosed ones.

A complete file is read through its summary (:class:`mcap.reader.SeekingReader`). A file that
was not closed (the recorder crashed or was killed) has no summary: it is read with
:class:`mcap.reader.NonSeekingReader` in file order, which yields every complete chunk and then
fails on the cut-off record; the reader stops there, sets :attr:`BagReader.truncated` and warns.
A bag directory without ``metadata.yaml`` (rosbag2 writes it at close) is read from its
``<name>_<n>.mcap`` files in split order.

Messages come as :class:`BagMessage` (raw CDR bytes); :meth:`BagReader.decoded` adds the
message objects of :mod:`mcap_ros2.decoder`; :meth:`BagReader.series` extracts the numeric
fields of the stamped types the analysis needs into numpy arrays without building objects.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import re
import struct
from typing import Any, Callable, Iterable, Iterator, Literal, NamedTuple
import warnings
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader
import numpy as np

from resonant_ctrl.bag.qos import load_yaml, parse_profiles, QosProfileData

MCAP_MAGIC = b'\x89MCAP0\r\n'
_SPLIT_INDEX = re.compile(r'_(\d+)\.mcap$')

#: ``progress(done, total)`` callback; ``total`` is 0 when unknown.
Progress = Callable[[int, int], None]


class BagReadError(Exception):
    """The path is not a readable bag; the message names the path."""


class MissingTopicsError(BagReadError):
    """The bag lacks topics that are needed; :attr:`missing` names them."""

    def __init__(self, path: Path, missing: Iterable[str], available: Iterable[str]) -> None:
        self.missing = sorted(missing)
        self.available = sorted(available)
        super().__init__(
            f'bag {path} lacks the topic(s) {", ".join(self.missing)} '
            f'(it has: {", ".join(self.available) or "no topics"})')


class BagWarning(UserWarning):
    """Something about the bag is off, but it can be read."""


class TruncatedBagWarning(BagWarning):
    """A file of the bag was not closed; only its complete chunks were read."""


class BagMessage(NamedTuple):
    """One message as stored: topic, type, receive and send time [ns], raw CDR bytes."""

    topic: str
    type_name: str
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True)
class TopicInfo:
    """A topic of the bag: type, message count over all files, offered QoS."""

    name: str
    type_name: str
    count: int
    qos: tuple[QosProfileData, ...] = ()
    type_hash: str = ''
    #: The schema text (``ros2msg``) stored in the file.
    definition: str = field(default='', repr=False)
    schema_encoding: str = field(default='ros2msg', repr=False)


@dataclass
class Series:
    """
    The numeric content of one topic as arrays, in file order.

    Attributes
    ----------
    topic, type_name
        Topic name and type.
    log_ns, publish_ns
        Receive and send times [ns], int64.
    stamp_ns
        ``header.stamp`` (or ``clock`` of ``rosgraph_msgs/Clock``) [ns], int64; ``None`` for
        types without one.
    values
        Per type: ``point`` (N, 3) for PointStamped; ``position``, ``velocity``, ``effort``
        (N, J, NaN where a message has fewer entries) for JointState; ``data`` (N,) for
        Float64, and for String (Python strings).
    names
        JointState joint names of the first message.

    """

    topic: str
    type_name: str
    log_ns: np.ndarray
    publish_ns: np.ndarray
    stamp_ns: np.ndarray | None = None
    values: dict[str, np.ndarray] = field(default_factory=dict)
    names: tuple[str, ...] = ()

    def __len__(self) -> int:
        """Return the number of messages."""
        return len(self.log_ns)


@dataclass
class _File:
    path: Path
    complete: bool
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    counts: dict[int, int]
    start: int = 0
    end: int = 0
    error: str = ''
    #: Chunk indexes of a closed, chunked file (the fast path of :meth:`BagReader.series`).
    chunk_indexes: list = field(default_factory=list)


def _split_index(path: Path) -> int:
    match = _SPLIT_INDEX.search(path.name)
    return int(match.group(1)) if match else -1


class BagReader:
    """
    Read a rosbag2 bag directory or a bare ``.mcap`` file.

    Parameters
    ----------
    path
        The bag directory (with or without ``metadata.yaml``) or one ``.mcap`` file.

    Raises
    ------
    BagReadError
        If the path does not exist, is not a bag or an MCAP file, or a listed file is missing.

    Warns
    -----
    TruncatedBagWarning
        If a file was not closed; :attr:`truncated` is then True.

    Examples
    --------
    >>> with BagReader('run1') as bag:                                    # doctest: +SKIP
    ...     bag.require('/joint_states')
    ...     for msg, obj in bag.decoded(['/joint_states']):
    ...         print(msg.log_time, obj.position)

    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.metadata: dict[str, Any] | None = None
        self.warnings: list[str] = []
        self._files = [self._inspect(p) for p in self._resolve_files()]
        self.topics = self._collect_topics()

    # ----------------------------------------------------------------------------------------
    # opening

    def _resolve_files(self) -> list[Path]:
        path = self.path
        if not path.exists():
            raise BagReadError(f'no such bag or file: {path}')
        if path.is_file():
            with open(path, 'rb') as stream:
                head = stream.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                raise BagReadError(f'not a rosbag2 bag or MCAP file (bad magic): {path}')
            return [path]
        meta_path = path / 'metadata.yaml'
        if meta_path.is_file():
            try:
                doc = load_yaml(meta_path.read_text(encoding='utf-8'))
                info = doc['rosbag2_bagfile_information']
                names = [Path(p).name for p in info['relative_file_paths']]
            except (ValueError, KeyError, TypeError, OSError) as err:
                raise BagReadError(f'not a rosbag2 bag (bad {meta_path}: {err})') from None
            if info.get('storage_identifier', 'mcap') != 'mcap':
                raise BagReadError(
                    f'bag {path} uses storage {info.get("storage_identifier")!r}, not mcap')
            self.metadata = info
            files = [path / name for name in names]
            missing = [str(f) for f in files if not f.is_file()]
            if missing:
                raise BagReadError(f'bag {path} lacks its file(s): {", ".join(missing)}')
            return files
        files = sorted(path.glob('*.mcap'), key=lambda p: (_split_index(p), p.name))
        if not files:
            raise BagReadError(
                f'not a rosbag2 bag (no metadata.yaml and no .mcap file): {path}')
        self._warn(f'{meta_path} is missing (the recording was not closed); reading '
                   f'{len(files)} .mcap file(s) in split order')
        return files

    def _warn(self, text: str, category: type[Warning] = BagWarning) -> None:
        self.warnings.append(text)
        warnings.warn(text, category, stacklevel=4)

    def _inspect(self, path: Path) -> _File:
        """Read a file's summary, or scan it when it has none (not closed)."""
        with open(path, 'rb') as stream:
            head = stream.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC and len(head) == len(MCAP_MAGIC):
                raise BagReadError(f'not an MCAP file (bad magic): {path}')
            stream.seek(0)
            summary = None
            if head == MCAP_MAGIC:
                try:
                    summary = SeekingReader(stream).get_summary()
                except (McapError, struct.error, OSError, ValueError):
                    summary = None
            if summary is not None and summary.statistics is not None:
                stats = summary.statistics
                return _File(path, True, dict(summary.schemas), dict(summary.channels),
                             dict(stats.channel_message_counts), stats.message_start_time,
                             stats.message_end_time, chunk_indexes=list(summary.chunk_indexes))
            stream.seek(0)
            info = _File(path, summary is not None, {}, {}, {})
            start, end = 1 << 64, 0
            try:
                for record in StreamReader(stream, validate_crcs=True).records:
                    if isinstance(record, Message):
                        info.counts[record.channel_id] = info.counts.get(record.channel_id, 0) + 1
                        start = min(start, record.log_time)
                        end = max(end, record.log_time)
                    elif isinstance(record, Schema):
                        info.schemas[record.id] = record
                    elif isinstance(record, Channel):
                        info.channels[record.id] = record
            except Exception as err:  # noqa: B902 - any failure past the last complete record
                info.complete = False
                info.error = f'{type(err).__name__}: {err}'.rstrip(': ')
            info.start, info.end = (start, end) if end else (0, 0)
        if not info.complete:
            self._warn(
                f'{path} was not closed (recording crashed or was killed): read '
                f'{sum(info.counts.values())} messages from its complete chunks, the rest is '
                f'lost ({info.error})', TruncatedBagWarning)
        return info

    def _collect_topics(self) -> dict[str, TopicInfo]:
        counts: dict[str, int] = {}
        first: dict[str, tuple[Channel, Schema | None]] = {}
        for info in self._files:
            for cid, channel in info.channels.items():
                counts[channel.topic] = counts.get(channel.topic, 0) + info.counts.get(cid, 0)
                if channel.topic not in first:
                    first[channel.topic] = (channel, info.schemas.get(channel.schema_id))
        topics = {}
        for name, (channel, schema) in first.items():
            try:
                qos = tuple(parse_profiles(channel.metadata.get('offered_qos_profiles', '')))
            except ValueError:
                qos = ()
            topics[name] = TopicInfo(
                name=name, type_name=schema.name if schema else '', count=counts[name], qos=qos,
                type_hash=channel.metadata.get('topic_type_hash', ''),
                definition=schema.data.decode('utf-8', 'replace') if schema else '',
                schema_encoding=schema.encoding if schema else '')
        return topics

    # ----------------------------------------------------------------------------------------
    # public API

    @property
    def files(self) -> list[Path]:
        """Return the ``.mcap`` files, in split order."""
        return [info.path for info in self._files]

    @property
    def truncated(self) -> bool:
        """Whether a file was not closed, so that its open chunk is lost."""
        return any(not info.complete for info in self._files)

    @property
    def message_count(self) -> int:
        """Messages over all files and topics."""
        return sum(t.count for t in self.topics.values())

    @property
    def start_ns(self) -> int:
        """First log time [ns] (0 for an empty bag)."""
        starts = [i.start for i in self._files if i.counts]
        return min(starts) if starts else 0

    @property
    def end_ns(self) -> int:
        """Last log time [ns] (0 for an empty bag)."""
        ends = [i.end for i in self._files if i.counts]
        return max(ends) if ends else 0

    def require(self, *topics: str) -> None:
        """
        Raise unless every topic is in the bag.

        Parameters
        ----------
        *topics
            Topic names.

        Raises
        ------
        MissingTopicsError
            Naming the missing topics and the available ones.

        """
        missing = [t for t in topics if t not in self.topics]
        if missing:
            raise MissingTopicsError(self.path, missing, self.topics)

    def messages(self, topics: Iterable[str] | None = None,
                 log_time_order: bool = False) -> Iterator[BagMessage]:
        """
        Iterate over the messages, file after file.

        Parameters
        ----------
        topics
            Only these topics; all when ``None``.
        log_time_order
            Sort by log time within each complete file (file order is write order, which is
            what a recorder receives; sorting costs time and memory).

        Yields
        ------
        BagMessage
            Topic, type, log time, publish time and raw CDR bytes.

        """
        wanted = None if topics is None else set(topics)
        for info in self._files:
            for schema, channel, message in self._iter_file(info, wanted, log_time_order):
                yield BagMessage(channel.topic, schema.name if schema else '', message.log_time,
                                 message.publish_time, message.data)

    def _iter_file(self, info: _File, wanted: set[str] | None,
                   log_time_order: bool) -> Iterator[tuple[Schema | None, Channel, Message]]:
        if wanted is not None and not any(c.topic in wanted for c in info.channels.values()):
            return
        with open(info.path, 'rb') as stream:
            if info.complete:
                yield from SeekingReader(stream).iter_messages(
                    topics=None if wanted is None else list(wanted),
                    log_time_order=log_time_order)
                return
            iterator = NonSeekingReader(stream, validate_crcs=True).iter_messages(
                topics=None if wanted is None else list(wanted), log_time_order=False)
            while True:
                try:
                    item = next(iterator)
                except StopIteration:
                    return
                except Exception:  # noqa: B902 - the cut-off end of an unclosed file
                    return
                yield item

    def decoded(self, topics: Iterable[str] | None = None,
                log_time_order: bool = False) -> Iterator[tuple[BagMessage, Any]]:
        """
        Iterate over messages with their decoded objects (:mod:`mcap_ros2` dynamic decoder).

        Parameters
        ----------
        topics
            Only these topics; all when ``None``.
        log_time_order
            As for :meth:`messages`.

        Yields
        ------
        tuple[BagMessage, Any]
            The stored message and its decoded object (attributes as the ``.msg`` fields).

        """
        try:
            from mcap_ros2.decoder import DecoderFactory
        except ImportError as err:
            raise ImportError('BagReader.decoded needs the mcap-ros2-support package '
                              '(pip install mcap-ros2-support)') from err

        wanted = None if topics is None else set(topics)
        for info in self._files:
            # Schema ids are per file; so are the factory's cached decoders.
            factory = DecoderFactory()
            decoders: dict[int, Callable[[bytes], Any]] = {}
            for schema, channel, message in self._iter_file(info, wanted, log_time_order):
                decoder = decoders.get(channel.id)
                if decoder is None:
                    decoder = factory.decoder_for(channel.message_encoding, schema)
                    if decoder is None:
                        raise BagReadError(
                            f'cannot decode {channel.topic} in {info.path}: encoding '
                            f'{channel.message_encoding!r}, schema {schema and schema.encoding!r}')
                    decoders[channel.id] = decoder
                yield (BagMessage(channel.topic, schema.name if schema else '', message.log_time,
                                  message.publish_time, message.data), decoder(message.data))

    def metadata_records(self) -> dict[str, dict[str, str]]:
        """
        Return the MCAP metadata records by name (the first file's, where several have one).

        Returns
        -------
        dict[str, dict[str, str]]
            Record name to its key/value map; includes ``rosbag2`` for closed files.

        """
        records: dict[str, dict[str, str]] = {}
        for info in self._files:
            with open(info.path, 'rb') as stream:
                reader = (SeekingReader(stream) if info.complete
                          else NonSeekingReader(stream, validate_crcs=True))
                try:
                    for record in reader.iter_metadata():
                        records.setdefault(record.name, dict(record.metadata))
                except Exception:  # noqa: B902 - the cut-off end of an unclosed file
                    pass
        return records

    def series(self, topics: Iterable[str], progress: Progress | None = None,
               ) -> dict[str, Series]:
        """
        Extract stamps and numeric fields of topics into arrays, in one pass over the bag.

        PointStamped, JointState, Float64, String and Clock (little-endian CDR) are read from
        the bytes; other types give only times, plus ``header.stamp`` through the generic
        decoder when they have a header.

        Parameters
        ----------
        topics
            Topic names; those not in the bag are left out of the result.
        progress
            Called as ``progress(done, total)`` every few thousand messages and at the end.

        Returns
        -------
        dict[str, Series]
            Per present topic.

        """
        present = [t for t in dict.fromkeys(topics) if t in self.topics]
        total = sum(self.topics[t].count for t in present)
        acc = {t: _Accumulator(self.topics[t]) for t in present}
        done = 0
        items: Iterator[tuple[_Accumulator, int, int, bytes | memoryview]]
        for info in self._files:
            if info.chunk_indexes:
                channels = {cid: acc[c.topic] for cid, c in info.channels.items()
                            if c.topic in acc}
                items = _fast_messages(info, channels)
            else:
                items = ((acc[m.topic], m.log_time, m.publish_time, m.data)
                         for m in self._file_messages(info, set(present)))
            for target, log_time, publish_time, data in items:
                target.add(log_time, publish_time, data)
                done += 1
                if progress is not None and not done & 0xFFF:
                    progress(done, total)
        if progress is not None:
            progress(done, total)
        return {t: a.finish(t) for t, a in acc.items()}

    def _file_messages(self, info: _File, wanted: set[str] | None) -> Iterator[BagMessage]:
        for schema, channel, message in self._iter_file(info, wanted, False):
            yield BagMessage(channel.topic, schema.name if schema else '', message.log_time,
                             message.publish_time, message.data)

    def __enter__(self) -> BagReader:
        """Return the reader."""
        return self

    def __exit__(self, *exc_info: Any) -> None:
        """Nothing to release: files are opened per iteration."""


# --------------------------------------------------------------------------------------------
# direct CDR field extraction (XCDR1 little endian, as rmw_fastrtps and rmw_cyclonedds write)

_I4 = struct.Struct('<i')
_U4 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_POINT = struct.Struct('<3d')
_F8 = struct.Struct('<d')


def _header(data: bytes | memoryview) -> tuple[int, int]:
    """Return ``(stamp_ns, offset after frame_id)`` of a message starting with a Header."""
    sec, nsec = _STAMP.unpack_from(data, 4)
    (length,) = _U4.unpack_from(data, 12)
    return sec * 1_000_000_000 + nsec, 16 + length


def _align(pos: int, size: int) -> int:
    """Align an absolute offset to ``size`` relative to the CDR origin after the 4-byte header."""
    return 4 + ((pos - 4 + size - 1) & -size)


def _float64_seq(data: bytes | memoryview, pos: int) -> tuple[tuple[float, ...], int]:
    pos = _align(pos, 4)
    (count,) = _U4.unpack_from(data, pos)
    pos += 4
    if not count:
        return (), pos
    pos = _align(pos, 8)
    end = pos + 8 * count
    return struct.unpack_from(f'<{count}d', data, pos), end


class _Accumulator:
    """Collect one topic's fields message by message, then stack them into arrays."""

    def __init__(self, topic: TopicInfo) -> None:
        self.topic = topic
        self.type_name = type_name = topic.type_name
        self.log: list[int] = []
        self.pub: list[int] = []
        self.stamp: list[int] = []
        self.rows: list[Any] = []
        self.names: tuple[str, ...] | None = None
        self._decoder: Callable[[bytes], Any] | Literal[False] | None = None
        self.add = {
            'geometry_msgs/msg/PointStamped': self._point_stamped,
            'sensor_msgs/msg/JointState': self._joint_state,
            'std_msgs/msg/Float64': self._float64,
            'std_msgs/msg/String': self._string,
            'rosgraph_msgs/msg/Clock': self._clock,
        }.get(type_name, self._generic)

    def _times(self, log_time: int, publish_time: int) -> None:
        self.log.append(log_time)
        self.pub.append(publish_time)

    def _point_stamped(self, log_time: int, publish_time: int, data: bytes | memoryview) -> None:
        if data[1] != 1:
            return self._generic(log_time, publish_time, data)
        stamp, pos = _header(data)
        self._times(log_time, publish_time)
        self.stamp.append(stamp)
        self.rows.append(_POINT.unpack_from(data, _align(pos, 8)))

    def _joint_state(self, log_time: int, publish_time: int, data: bytes | memoryview) -> None:
        if data[1] != 1:
            return self._generic(log_time, publish_time, data)
        stamp, pos = _header(data)
        pos = _align(pos, 4)
        (count,) = _U4.unpack_from(data, pos)
        pos += 4
        names = []
        for _ in range(count):
            pos = _align(pos, 4)
            (length,) = _U4.unpack_from(data, pos)
            if self.names is None:
                names.append(bytes(data[pos + 4:pos + 3 + length]).decode('utf-8', 'replace'))
            pos += 4 + length
        if self.names is None:
            self.names = tuple(names)
        position, pos = _float64_seq(data, pos)
        velocity, pos = _float64_seq(data, pos)
        effort, pos = _float64_seq(data, pos)
        self._times(log_time, publish_time)
        self.stamp.append(stamp)
        self.rows.append((position, velocity, effort))

    def _float64(self, log_time: int, publish_time: int, data: bytes | memoryview) -> None:
        if data[1] != 1:
            return self._generic(log_time, publish_time, data)
        self._times(log_time, publish_time)
        self.rows.append(_F8.unpack_from(data, 4)[0])

    def _string(self, log_time: int, publish_time: int, data: bytes | memoryview) -> None:
        if data[1] != 1:
            return self._generic(log_time, publish_time, data)
        (length,) = _U4.unpack_from(data, 4)
        self._times(log_time, publish_time)
        self.rows.append(bytes(data[8:8 + max(length - 1, 0)]).decode('utf-8', 'replace'))

    def _clock(self, log_time: int, publish_time: int, data: bytes | memoryview) -> None:
        if data[1] != 1:
            return self._generic(log_time, publish_time, data)
        sec, nsec = _STAMP.unpack_from(data, 4)
        self._times(log_time, publish_time)
        self.stamp.append(sec * 1_000_000_000 + nsec)

    def _generic(self, log_time: int, publish_time: int, data: bytes | memoryview) -> None:
        """Keep the times, and header.stamp through mcap_ros2 when the type has a header."""
        self._times(log_time, publish_time)
        if self._decoder is None:
            self._decoder = _generic_decoder(self.topic)
        if self._decoder is False:
            return
        obj = self._decoder(bytes(data))
        header = getattr(obj, 'header', None)
        stamp = getattr(header, 'stamp', None)
        if stamp is not None:
            self.stamp.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
        if self.type_name == 'std_msgs/msg/Float64':
            self.rows.append(float(obj.data))
        elif self.type_name == 'std_msgs/msg/String':
            self.rows.append(str(obj.data))
        elif self.type_name == 'geometry_msgs/msg/PointStamped':
            self.rows.append((obj.point.x, obj.point.y, obj.point.z))
        elif self.type_name == 'sensor_msgs/msg/JointState':
            if self.names is None:
                self.names = tuple(obj.name)
            self.rows.append((tuple(obj.position), tuple(obj.velocity), tuple(obj.effort)))

    def finish(self, topic: str) -> Series:
        series = Series(topic=topic, type_name=self.type_name,
                        log_ns=np.asarray(self.log, np.int64),
                        publish_ns=np.asarray(self.pub, np.int64), names=self.names or ())
        if self.stamp and len(self.stamp) == len(self.log):
            series.stamp_ns = np.asarray(self.stamp, np.int64)
        n = len(self.log)
        if self.type_name == 'geometry_msgs/msg/PointStamped':
            series.values['point'] = np.asarray(self.rows, float).reshape(n, 3)
        elif self.type_name == 'std_msgs/msg/Float64':
            series.values['data'] = np.asarray(self.rows, float).reshape(n)
        elif self.type_name == 'std_msgs/msg/String':
            series.values['data'] = np.asarray(self.rows, dtype=object).reshape(n)
        elif self.type_name == 'sensor_msgs/msg/JointState':
            for k, key in enumerate(('position', 'velocity', 'effort')):
                column = [row[k] for row in self.rows]
                widths = {len(c) for c in column}
                if len(widths) <= 1:
                    out = np.asarray(column, float).reshape(n, widths.pop() if widths else 0)
                else:
                    out = np.full((n, max(widths)), np.nan)
                    for i, values in enumerate(column):
                        out[i, :len(values)] = values
                series.values[key] = out
        return series


_RECORD = struct.Struct('<BQ')
_MESSAGE = struct.Struct('<HIQQ')


def _decompress(chunk: Chunk) -> bytes:
    """Return the records of a chunk, decompressed and CRC-checked."""
    if chunk.compression == 'zstd':
        import zstandard
        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == 'lz4':
        import lz4.frame
        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == '':
        data = chunk.data
    else:
        raise BagReadError(f'unsupported chunk compression {chunk.compression!r}')
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise BagReadError('chunk CRC mismatch')
    return data


def _fast_messages(info: _File, targets: dict[int, _Accumulator],
                   ) -> Iterator[tuple[_Accumulator, int, int, memoryview]]:
    """
    Yield ``(target, log_time, publish_time, data)`` of the wanted channels of a closed file.

    Reads the chunks listed in the summary and walks their records with one ``unpack_from``
    per record: about five times faster than building :class:`mcap.records.Message` objects.
    """
    if not targets:
        return
    with open(info.path, 'rb') as stream:
        for index in info.chunk_indexes:
            if index.message_index_offsets and not any(
                    cid in targets for cid in index.message_index_offsets):
                continue
            stream.seek(index.chunk_start_offset + 9)
            view = memoryview(_decompress(Chunk.read(ReadDataStream(stream))))
            pos, end = 0, len(view)
            while pos < end:
                opcode, length = _RECORD.unpack_from(view, pos)
                body = pos + 9
                pos = body + length
                if opcode == 5:
                    channel_id, _, log_time, publish_time = _MESSAGE.unpack_from(view, body)
                    target = targets.get(channel_id)
                    if target is not None:
                        yield target, log_time, publish_time, view[body + 22:pos]


def _generic_decoder(topic: TopicInfo) -> Callable[[bytes], Any] | Literal[False]:
    """Return the mcap_ros2 decoder for a topic's stored schema, or False if there is none."""
    if not topic.definition:
        return False
    try:
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:  # without mcap-ros2-support such topics keep their times only
        return False

    schema = Schema(id=1, name=topic.type_name, encoding=topic.schema_encoding,
                    data=topic.definition.encode('utf-8'))
    try:
        return DecoderFactory().decoder_for('cdr', schema) or False
    except McapError:
        return False
