"""Read rosbag2 MCAP bags, ours or anyone's, and recover bags cut short by a crash.

:class:`BagReader` opens a bag directory (``metadata.yaml`` + ``*.mcap``) or a
single ``.mcap`` file. A complete file is read through its summary (indexed);
a file without a valid footer (the recorder was killed) is read sequentially up to
its last complete record, and :attr:`BagReader.recovered` says so. Every fault a
user can cause (missing path, not MCAP, not a ROS 2 bag, damaged data) raises
:class:`~.errors.BagError` with one line naming the file.

:func:`validate` is the strict check used by the tests: chunk CRCs, the data
section CRC and the summary CRC, and the summary's statistics against a full scan.
"""

import io
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Self

import yaml
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader

from auv_reconfig.core.files import BAG_LIMIT, YAML_LIMIT, FileRefused, read_bytes

from .errors import BagError

try:
    from zstandard import ZstdError
except ImportError:  # pragma: no cover - mcap needs zstandard for zstd chunks anyway
    ZstdError = McapError  # type: ignore[misc,assignment]  # the same role without zstandard

# What a damaged or cut file can raise from inside the mcap library.
_DAMAGE = (McapError, struct.error, EOFError, ValueError, KeyError, IndexError, zlib.error,
           ZstdError)

MAGIC = b'\x89MCAP0\r\n'
_FOOTER_LEN = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc


@dataclass(frozen=True)
class TopicInfo:
    """One recorded topic."""

    name: str
    type: str  # pkg/msg/Type
    count: int
    serialization_format: str
    offered_qos_profiles: str  # YAML, as in the channel metadata
    definition: str  # complete ros2msg text ('' when the bag has none)


@dataclass(frozen=True)
class RawMessage:
    """One recorded message: serialized bytes and nanosecond timestamps."""

    topic: str
    type: str
    log_time: int
    publish_time: int
    data: bytes
    sequence: int = 0


_SEGMENT = re.compile(r'bag(-[1-9][0-9]*)?')


def bag_segments(path: str | Path) -> list[Path]:
    """The bags to read for ``path``, in recording order.

    A bag (directory or ``.mcap``) is itself. A run folder — a directory that is
    not a bag and holds ``bag``, ``bag-2``, … (the recorder restarted by the
    bring-up writes the next one) — gives every segment of its recording.
    """
    path = Path(path)
    if path.is_dir() and not (path / 'metadata.yaml').exists() \
            and not any(path.glob('*.mcap')):
        found = [p for p in path.iterdir() if p.is_dir() and _SEGMENT.fullmatch(p.name)]
        if found:
            return sorted(found, key=lambda p: int(p.name[4:] or 1))
    return [path]


def find_mcap(path: str | Path) -> Path:
    """The MCAP file of a bag directory or file path; BagError when there is none.

    A path that is neither a directory nor a regular file (a FIFO, ``/dev/zero``)
    is refused, and so is a ``metadata.yaml`` that is not a regular file of at most
    ``core.files.YAML_LIMIT`` bytes.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag (neither a directory nor a file)')
    if not path.is_dir():
        return path  # read_mcap_bytes refuses it unless it is a regular file
    meta = path / 'metadata.yaml'
    if meta.exists() or meta.is_symlink():
        try:
            text = read_bytes(meta, YAML_LIMIT, 'YAML file').decode('utf-8')
        except FileRefused as exc:
            raise BagError(str(exc)) from None
        except UnicodeDecodeError:
            raise BagError(f'{meta}: not a rosbag2 metadata file (not UTF-8 text)') from None
        try:
            info = yaml.safe_load(text)
            files = info['rosbag2_bagfile_information']['relative_file_paths']
        except (yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagError(f'{meta}: not a rosbag2 metadata file ({exc})') from None
        if info['rosbag2_bagfile_information'].get('storage_identifier', 'mcap') != 'mcap':
            raise BagError(f'{meta}: storage is not mcap (only MCAP bags are read)')
        for rel in files:
            if (path / rel).is_file():
                return path / rel
    found = sorted(path.glob('*.mcap'))
    if not found:
        raise BagError(f'{path}: no .mcap file in the bag directory')
    return found[0]


def _read_all(mcap_path):
    """The whole .mcap file (a regular file of at most ``core.files.BAG_LIMIT`` bytes)."""
    try:
        return read_bytes(mcap_path, BAG_LIMIT, 'bag file')
    except FileRefused as exc:
        raise BagError(str(exc)) from None


class BagReader:
    """A bag opened for reading. Holds the file in memory; usable as a context manager."""

    def __init__(self, path: str | Path):
        self.mcap_path = find_mcap(path)
        self._data = _read_all(self.mcap_path)
        if not self._data.startswith(MAGIC):
            raise BagError(f'{self.mcap_path}: not an MCAP file (bad magic)')
        self.recovered = False
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self._attachments: list[Attachment] = []
        self._metadata: dict[str, dict[str, str]] = {}
        self._messages: list[Message] | None = None  # filled when recovered
        try:
            self._open_indexed()
        except _DAMAGE:
            self._open_sequential()
        profile = self._profile
        if profile != 'ros2':
            raise BagError(f'{self.mcap_path}: MCAP profile is {profile!r}, not a ROS 2 bag')
        self.topics: dict[str, TopicInfo] = self._make_topics()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> Literal[False]:
        return False

    # -- opening ---------------------------------------------------------------------
    def _open_indexed(self):
        if not self._data.endswith(MAGIC) or len(self._data) < 2 * len(MAGIC) + _FOOTER_LEN:
            raise McapError('no footer')
        self._reader = SeekingReader(io.BytesIO(self._data), validate_crcs=True)
        self._profile = self._reader.get_header().profile
        summary = self._reader.get_summary()
        if summary is None or summary.statistics is None:
            raise McapError('no summary')
        self.schemas = dict(summary.schemas)
        self.channels = dict(summary.channels)
        self._counts = dict(summary.statistics.channel_message_counts)
        self._attachments = list(self._reader.iter_attachments())
        for m in self._reader.iter_metadata():
            self._metadata[m.name] = dict(m.metadata)

    def _open_sequential(self):
        self.recovered = True
        self._reader = None
        self._profile = None
        self._messages = []
        self._counts = {}
        stream = StreamReader(io.BytesIO(self._data), skip_magic=False, validate_crcs=True)
        records = stream.records
        try:
            for rec in records:
                if self._profile is None:
                    self._profile = getattr(rec, 'profile', None)
                if isinstance(rec, Schema):
                    self.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    self.channels[rec.id] = rec
                elif isinstance(rec, Message):
                    self._messages.append(rec)
                    self._counts[rec.channel_id] = self._counts.get(rec.channel_id, 0) + 1
                elif isinstance(rec, Attachment):
                    self._attachments.append(rec)
                elif isinstance(rec, Metadata):
                    self._metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    self.recovered = False
        except CRCValidationError as exc:
            raise BagError(f'{self.mcap_path}: damaged data ({exc})') from None
        except _DAMAGE:
            pass  # truncated: keep what was complete
        if self._profile is None:
            raise BagError(f'{self.mcap_path}: truncated before the MCAP header')
        # A chunk's messages are in arrival order; across chunks too, except for
        # clocks that step back; log-time order is what replay and reports want.
        self._messages.sort(key=lambda m: m.log_time)

    def _make_topics(self):
        topics = {}
        for cid, ch in sorted(self.channels.items()):
            schema = self.schemas.get(ch.schema_id)
            type_name = schema.name if schema is not None else ''
            definition = schema.data.decode('utf-8', 'replace') if schema is not None else ''
            topics[ch.topic] = TopicInfo(
                name=ch.topic, type=type_name, count=int(self._counts.get(cid, 0)),
                serialization_format=ch.message_encoding,
                offered_qos_profiles=ch.metadata.get('offered_qos_profiles', ''),
                definition=definition)
        return topics

    # -- contents --------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages in the bag (in the readable part, when recovered)."""
        return sum(t.count for t in self.topics.values())

    @property
    def attachments(self) -> dict[str, bytes]:
        """MCAP attachments: name -> bytes."""
        return {a.name: bytes(a.data) for a in self._attachments}

    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        """MCAP metadata records: name -> {key: value}."""
        return {k: dict(v) for k, v in self._metadata.items()}

    @property
    def bag_metadata(self) -> dict[str, Any]:
        """The rosbag2 bag metadata stored in the file ({} when absent, e.g. recovered)."""
        text = self._metadata.get('rosbag2', {}).get('serialized_metadata', '')
        try:
            return yaml.safe_load(text) or {} if text else {}
        except yaml.YAMLError:
            return {}

    def messages(self, topics: Iterable[str] | None = None, start: int | None = None,
                 end: int | None = None) -> Iterator[RawMessage]:
        """Iterate :class:`RawMessage` in log-time order.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics.
        start, end : int, optional
            Log-time window, ns, start inclusive, end exclusive.
        """
        wanted = None if topics is None else set(topics)
        ids = {cid for cid, ch in self.channels.items()
               if wanted is None or ch.topic in wanted}
        if self._messages is not None:
            source = (m for m in self._messages if m.channel_id in ids)
        else:
            source = self._iter_indexed(ids, start, end)
        for m in source:
            if start is not None and m.log_time < start:
                continue
            if end is not None and m.log_time >= end:
                continue
            ch = self.channels[m.channel_id]
            schema = self.schemas.get(ch.schema_id)
            yield RawMessage(ch.topic, schema.name if schema else '', m.log_time,
                             m.publish_time, bytes(m.data), m.sequence)

    def _iter_indexed(self, ids, start, end):
        topics = [self.channels[c].topic for c in ids]
        if not topics:
            return
        try:
            for _, _, m in self._reader.iter_messages(topics=topics, starting_at=start,
                                                      ending_before=end, log_time_order=True):
                yield m
        except CRCValidationError as exc:
            raise BagError(f'{self.mcap_path}: damaged data ({exc})') from None
        except _DAMAGE as exc:
            raise BagError(f'{self.mcap_path}: unreadable chunk ({exc})') from None

    def decoded(self, topics: Iterable[str] | None = None, start: int | None = None,
                end: int | None = None) -> Iterator[tuple[RawMessage, Any]]:
        """Iterate ``(RawMessage, message)`` with messages decoded from the bag's own schemas.

        Decoding uses ``mcap_ros2`` on each channel's stored ``ros2msg`` definition, so
        no message packages are needed. It tolerates trailing bytes after a message,
        which ``rclpy.serialization.serialize_message`` leaves for some types (stricter
        decoders refuse those). A topic whose definition is missing or unusable raises
        BagError naming it.
        """
        from mcap_ros2.decoder import DecoderFactory

        factory = DecoderFactory()
        decoders: dict[str, Callable[[bytes], Any]] = {}
        for raw in self.messages(topics, start, end):
            dec = decoders.get(raw.topic)
            if dec is None:
                dec = decoders[raw.topic] = self._decoder(factory, raw.topic)
            try:
                yield raw, dec(raw.data)
            except Exception as exc:  # a corrupt payload: name it, do not trace back
                raise BagError(f'{self.mcap_path}: cannot decode a {raw.topic} message at '
                               f'{raw.log_time} ns: {exc}') from None

    def _decoder(self, factory, topic):
        info = self.topics[topic]
        ch = next(c for c in self.channels.values() if c.topic == topic)
        schema = self.schemas.get(ch.schema_id)
        if schema is None or not schema.data:
            raise BagError(f'{self.mcap_path}: topic {topic} has no message definition; '
                           'cannot decode it')
        try:
            dec = factory.decoder_for(info.serialization_format, schema)
        except Exception as exc:  # mcap_ros2 raises plain errors for bad schemas
            raise BagError(f'{self.mcap_path}: cannot decode {topic} ({info.type}): '
                           f'{exc}') from None
        if dec is None:
            raise BagError(f'{self.mcap_path}: topic {topic} uses encoding '
                           f'{info.serialization_format!r} / schema {schema.encoding!r}; '
                           'only cdr with ros2msg is decoded')
        return dec


def validate(path: str | Path) -> dict[str, int]:
    """Strictly check a complete bag file; return a summary dict or raise BagError.

    Checks every chunk's CRC, the data-section CRC, the summary CRC in the footer,
    and that the summary's per-channel counts equal a full scan.
    """
    mcap_path = find_mcap(path)
    data = _read_all(mcap_path)
    if not (data.startswith(MAGIC) and data.endswith(MAGIC)):
        raise BagError(f'{mcap_path}: not a complete MCAP file (magic missing)')
    footer_at = len(data) - len(MAGIC) - _FOOTER_LEN
    opcode, _, summary_start, summary_offset_start, summary_crc = struct.unpack(
        '<BQQQI', data[footer_at:footer_at + _FOOTER_LEN])
    if opcode != Opcode.FOOTER:
        raise BagError(f'{mcap_path}: no footer record')
    if summary_start == 0:
        raise BagError(f'{mcap_path}: no summary section')
    if summary_crc:
        crc = zlib.crc32(data[summary_start:footer_at + 1 + 8 + 8 + 8])
        if crc != summary_crc:
            raise BagError(f'{mcap_path}: summary CRC mismatch ({crc:#x} != {summary_crc:#x})')
    counts: dict[int, int] = {}
    try:
        for rec in StreamReader(io.BytesIO(data), validate_crcs=True).records:
            if isinstance(rec, Message):
                counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
    except (CRCValidationError, *_DAMAGE) as exc:
        raise BagError(f'{mcap_path}: {exc}') from None
    summary = SeekingReader(io.BytesIO(data)).get_summary()
    assert summary is not None  # the footer's summary_start is not 0 (checked above)
    # A summary without its statistics record (optional in MCAP) raises AttributeError here.
    stats = dict(summary.statistics.channel_message_counts)  # type: ignore[union-attr]
    if {k: v for k, v in stats.items() if v} != counts:
        raise BagError(f'{mcap_path}: summary counts {stats} differ from the data {counts}')
    return {'channels': len(summary.channels), 'chunks': len(summary.chunk_indexes),
            'messages': sum(counts.values()), 'summary_crc': summary_crc}
