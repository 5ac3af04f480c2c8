"""Write rosbag2-compatible MCAP bags: ``<dir>/metadata.yaml`` beside ``<dir>/<name>_0.mcap``.

What makes the file a rosbag2 bag (so ``ros2 bag info/play``, Foxglove and
``rosbags`` open it), following rosbag2_storage_mcap (Jazzy):

* MCAP profile ``ros2``; per type a schema with encoding ``ros2msg`` holding the
  complete definition (:mod:`.msgdefs`); channels with message encoding ``cdr`` and
  metadata ``offered_qos_profiles`` (YAML) and ``topic_type_hash``;
* a metadata record ``rosbag2`` whose ``serialized_metadata`` is the bag metadata
  (the body of metadata.yaml) and ``ROS_DISTRO``;
* ``metadata.yaml`` (version 9) in the bag directory.

Crash safety: messages go into zstd-compressed chunks of at most ``chunk_size``
bytes, and a chunk is also closed after ``flush_interval`` seconds. Each closed
chunk is written, flushed and (``fsync=True``) synced before the next one starts,
so a process killed with SIGKILL leaves a file readable up to the last complete
chunk (:class:`~.reader.BagReader` recovers it), and ``metadata.yaml`` is kept up
to date at every flush. Timestamps are nanosecond UNIX times unless the caller
chooses another epoch. Not thread-safe: one thread writes.

A write that fails (a full disk, a file-size limit, an I/O error) ends the bag at
its last complete chunk: the file is cut back to the end of the last record that
was written whole, ``metadata.yaml`` is rewritten with what that part holds (when
there is room for it), no ``.tmp`` file is left, and :class:`BagWriteError` says so
in one line. The bag then reads back as one cut short (``BagReader.recovered``),
and ``auv-reconfig bag repair --output DIR`` writes a complete copy elsewhere.
"""

import errno
import os
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, BinaryIO, Literal, Self

import yaml
from mcap.writer import CompressionType, Writer

from .errors import BagError, BagWriteError
from .msgdefs import DefinitionNotFound, full_definition, normalize_type, type_hash
from .qos import dump_profiles, load_profiles

METADATA_VERSION = 9  # rosbag2 Jazzy
ROS_DISTRO = 'jazzy'
LIBRARY = 'auv_reconfig.recording'
# libyaml's emitter when PyYAML has it (the same text, a quarter of the time: the recorder
# rewrites metadata.yaml every second while it records).
_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)
# Record overhead of a Message inside a chunk: opcode + length + channel id +
# sequence + two times; plus its message-index entry.
_MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8 + 16


@dataclass
class _Topic:
    name: str
    type: str
    channel_id: int
    serialization_format: str
    qos_profiles: list
    type_hash: str
    count: int = 0


@dataclass
class _Stats:
    start: int | None = None
    end: int | None = None
    count: int = 0
    chunks: int = 0
    flushes: list = field(default_factory=list)


class BagWriter:
    """A bag directory being written. Use as a context manager; ``close`` finishes it.

    Parameters
    ----------
    path : str or Path
        The bag directory; it must not exist yet (rosbag2's rule), unless it is empty.
    chunk_size : int
        Uncompressed bytes after which a chunk is closed (and the file synced).
    flush_interval : float
        Seconds of wall clock after which a non-empty chunk is closed anyway, s.
    fsync : bool
        ``os.fsync`` after every chunk, so a chunk survives a power cut, not only a kill.
    custom_data : dict of str to str
        Free key/values for metadata.yaml's ``custom_data``.
    definitions : callable, optional
        ``type -> ros2msg text``; default :func:`.msgdefs.full_definition`.
    """

    def __init__(self, path: str | Path, *, chunk_size: int = 256 * 1024,
                 flush_interval: float = 1.0, fsync: bool = True,
                 custom_data: Mapping[str, str] | None = None,
                 definitions: Callable[[str], str] | None = None):
        self.path = Path(path)
        if chunk_size < 1024:
            raise ValueError(f'chunk_size must be >= 1024 bytes, got {chunk_size}')
        if flush_interval <= 0:
            raise ValueError(f'flush_interval must be > 0 s, got {flush_interval}')
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError(f'{self.path}: bag output exists already (choose a new directory)')
        created = not self.path.exists()
        self.mcap_path = self.path / f'{self.path.name}_0.mcap'
        self.chunk_size = int(chunk_size)
        self.flush_interval = float(flush_interval)
        self.fsync = bool(fsync)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._definitions = definitions or full_definition
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._pending = 0
        self._last_flush = time.monotonic()
        self._last_meta = 0.0
        self._stats = _Stats()
        self._closed = False
        # the BagWriteError that ended the bag early, if one did
        self.failure: BagWriteError | None = None
        self._file: BinaryIO | None = None
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._file = open(self.mcap_path, 'wb')  # noqa: SIM115 - closed in close()
            # The mcap Writer never closes a chunk by itself (huge chunk_size): this class
            # closes it, so that every closed chunk is also flushed and synced.
            self._writer = Writer(self._file, chunk_size=2**62,
                                  compression=CompressionType.ZSTD, enable_data_crcs=True)
            self._writer.start(profile='ros2', library=LIBRARY)
            self._file.flush()
            self._write_metadata_yaml()
        except OSError as exc:
            self._discard(created)
            raise BagWriteError(f'{self.path}: cannot create the bag ({_why(exc)})',
                                _why(exc)) from None
        # What the file holds whole: its length and the counts of that part.
        self._good: tuple[int, dict[str, int], _Stats] = (
            self._file.tell(), {}, replace(self._stats))

    def _discard(self, created):
        """Remove what a bag that could not start left behind (best effort)."""
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass
        for f in (self.mcap_path, self.path / 'metadata.yaml', self.path / 'metadata.yaml.tmp'):
            f.unlink(missing_ok=True)
        if created:
            try:
                self.path.rmdir()
            except OSError:
                pass

    # -- context manager -------------------------------------------------------------
    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> Literal[False]:
        self.close()
        return False

    # -- topics ----------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str,
                  offered_qos: str | Iterable[Mapping[str, Any]] = (),
                  serialization_format: str = 'cdr', definition: str | None = None) -> str:
        """Register a topic; returns its name. ``offered_qos`` is a list of profile dicts.

        The full definition is looked up in the ament index unless given; a type without
        one is still recorded, with an empty schema (as rosbag2 does), so it stays
        replayable where the type is installed.
        """
        self._check_open()
        if name in self._topics:
            return name
        type_name = normalize_type(type_name)
        if type_name not in self._schemas:
            if definition is None:
                try:
                    definition = self._definitions(type_name)
                except DefinitionNotFound:
                    definition = ''
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding='ros2msg', data=definition.encode('utf-8'))
        profiles = load_profiles(offered_qos) if isinstance(offered_qos, str) else \
            list(offered_qos)
        digest = type_hash(type_name)
        metadata = {'offered_qos_profiles': dump_profiles(profiles)}
        if digest:
            metadata['topic_type_hash'] = digest
        channel_id = self._writer.register_channel(
            topic=name, message_encoding=serialization_format,
            schema_id=self._schemas[type_name], metadata=metadata)
        self._topics[name] = _Topic(name, type_name, channel_id, serialization_format,
                                    profiles, digest)
        return name

    @property
    def topics(self) -> dict[str, str]:
        """Registered topic names -> type names."""
        return {t.name: t.type for t in self._topics.values()}

    def has_topic(self, name: str) -> bool:
        """Whether ``name`` was added (per message: no dictionary built)."""
        return name in self._topics

    def counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return {t.name: t.count for t in self._topics.values()}

    # -- data ------------------------------------------------------------------------
    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None
              ) -> None:
        """Append one serialized (CDR) message; times in ns. Closes the chunk when due."""
        self._check_open()
        try:
            t = self._topics[topic]
        except KeyError:
            raise BagError(f'{self.mcap_path}: topic {topic!r} was not added') from None
        log_time = int(log_time)
        try:
            self._writer.add_message(channel_id=t.channel_id, log_time=log_time,
                                     data=bytes(data), publish_time=log_time
                                     if publish_time is None else int(publish_time),
                                     sequence=t.count)
        except OSError as exc:
            self._fail(exc)
        t.count += 1
        s = self._stats
        s.count += 1
        s.start = log_time if s.start is None else min(s.start, log_time)
        s.end = log_time if s.end is None else max(s.end, log_time)
        self._pending += len(data) + _MESSAGE_OVERHEAD
        if self._pending >= self.chunk_size:
            self.flush()
        else:
            self.poll()

    def poll(self) -> None:
        """Close the open chunk if it is older than ``flush_interval``; call it when idle."""
        if self._pending and time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk, write it out and sync; refresh metadata.yaml (≤ 1/s)."""
        self._check_open()
        assert self._file is not None  # opened by __init__, which raises without it
        try:
            if self._pending:
                self._writer.flush()
                self._stats.chunks += 1
                if self.fsync:
                    os.fsync(self._file.fileno())
                self._pending = 0
                self._mark_good()
            self._last_flush = time.monotonic()
            if self._last_flush - self._last_meta >= 1.0:
                self._write_metadata_yaml()
        except OSError as exc:
            self._fail(exc)

    def _mark_good(self, chunk=True):
        """The file holds every record written so far, whole: remember where it ends.

        ``chunk``: the messages written so far are all in it (a chunk was just
        closed); otherwise (an attachment or a metadata record was written while
        messages wait in the open chunk) only the length moves on.
        """
        if chunk:
            self._good = (self._file.tell(), self.counts(), replace(self._stats))
        else:
            self._good = (self._file.tell(), *self._good[1:])

    def _fail(self, exc):
        """A write failed: end the bag at its last complete chunk and raise BagWriteError."""
        end, counts, stats = self._good
        self._closed = True
        try:
            self._file.close()  # its buffer is lost with the failed write: cut back below
        except OSError:
            pass
        try:
            os.truncate(self.mcap_path, end)
        except OSError:
            pass
        for name, t in self._topics.items():
            t.count = counts.get(name, 0)
        self._stats = stats
        try:
            self._write_metadata_yaml()
        except OSError:
            pass  # the previous metadata.yaml stays: behind, but true
        seconds = (stats.end - stats.start) * 1e-9 if stats.count else 0.0
        self.failure = BagWriteError(
            f'{self.mcap_path}: cannot write ({_why(exc)}): the bag ends at its last complete '
            f'chunk, {stats.count} messages over {seconds:.1f} s '
            f'(auv-reconfig bag repair --output DIR writes a complete copy elsewhere)',
            _why(exc))
        raise self.failure from None

    def add_attachment(self, name: str, data: bytes, media_type: str = 'application/octet-stream',
                       log_time: int | None = None, create_time: int = 0) -> None:
        """Store a file (e.g. the mission YAML) as an MCAP attachment; written at once."""
        self._check_open()
        assert self._file is not None  # opened by __init__, which raises without it
        now = time.time_ns() if log_time is None else int(log_time)
        try:
            self._writer.add_attachment(create_time=int(create_time), log_time=now, name=name,
                                        media_type=media_type, data=bytes(data))
            self._file.flush()
            self._mark_good(chunk=not self._pending)
        except OSError as exc:
            self._fail(exc)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Store a key/value record (str -> str) in the MCAP file; written at once."""
        self._check_open()
        assert self._file is not None  # opened by __init__, which raises without it
        if name == 'rosbag2':
            raise BagError(f'{self.mcap_path}: metadata name "rosbag2" is reserved')
        try:
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
            self._file.flush()
            self._mark_good(chunk=not self._pending)
        except OSError as exc:
            self._fail(exc)

    # -- finishing -------------------------------------------------------------------
    def bag_metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping for what is written so far."""
        s = self._stats
        start = s.start or 0
        duration = 0
        if s.count:
            assert s.start is not None and s.end is not None  # set by the first message
            duration = s.end - s.start
        rel = self.mcap_path.name
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': s.count,
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': t.name,
                    'type': t.type,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': t.qos_profiles,
                    'type_description_hash': t.type_hash,
                }, 'message_count': t.count}
                for t in self._topics.values()
            ],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [rel],
            'files': [{'path': rel, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': s.count}],
            'custom_data': dict(self.custom_data),
            'ros_distro': ROS_DISTRO,
        }

    def _write_metadata_yaml(self):
        text = yaml.dump({'rosbag2_bagfile_information': self.bag_metadata()},
                         Dumper=_DUMPER, default_flow_style=False, sort_keys=False)
        tmp = self.path / 'metadata.yaml.tmp'
        try:
            tmp.write_text(text, encoding='utf-8')
            tmp.replace(self.path / 'metadata.yaml')
        except OSError:
            tmp.unlink(missing_ok=True)
            raise
        self._last_meta = time.monotonic()

    def close(self) -> None:
        """Finish the MCAP file (summary, indexes, ``rosbag2`` record) and metadata.yaml."""
        if self._closed:
            return
        assert self._file is not None  # opened by __init__, which raises without it
        try:
            self._writer.flush()
            if self.fsync:
                os.fsync(self._file.fileno())
            self._mark_good()
            body = yaml.dump(self.bag_metadata(), Dumper=_DUMPER, default_flow_style=False,
                             sort_keys=False).strip()
            self._writer.add_metadata('rosbag2', {'serialized_metadata': body,
                                                  'ROS_DISTRO': ROS_DISTRO})
            self._writer.finish()
            self._file.flush()
            if self.fsync:
                os.fsync(self._file.fileno())
            self._file.close()
            self._closed = True
            self._write_metadata_yaml()
        except OSError as exc:
            if self._closed:  # the file is complete; only metadata.yaml could not be written
                raise BagWriteError(f'{self.path / "metadata.yaml"}: cannot write '
                                    f'({_why(exc)}); the .mcap file is complete',
                                    _why(exc)) from None
            self._fail(exc)

    def _check_open(self):
        if self.failure is not None:
            raise self.failure
        if self._closed:
            raise BagError(f'{self.mcap_path}: bag is closed')


def _why(exc):
    """The reason of an OSError in words ('No space left on device')."""
    return exc.strerror or os.strerror(exc.errno or errno.EIO)
