"""Reading a file the project is pointed at: a regular file under a stated size, or one line.

Every file the project reads as input goes through :func:`read_bytes` — vehicle,
mission, study, configuration and plan YAML (``core.schema.load_yaml``), a bag's
``metadata.yaml`` and its ``.mcap`` (``recording.reader``), the files the recorder
attaches to its bag. Before a byte is read the file must be a regular file (not a
directory, FIFO, socket or device such as ``/dev/zero``, which would never end or
block forever) no larger than the limit of its kind; the read itself stops one
byte past the limit, so a file that grows, or lies about its size (``/proc``),
cannot take the memory either. A refusal is a :class:`FileRefused`, a ``ValueError``
whose message is one line naming the file, so the commands print it and exit 2.

Every file the project writes for others to read (results, statistics, plans,
counts) goes through :func:`write_atomic`: a reader, or a crash, sees the old file
or the new one whole, never half of one, and a failed write leaves no ``.tmp``.
"""

import os
import stat
from pathlib import Path

MiB = 1 << 20
YAML_LIMIT = 4 * MiB  # bytes of a YAML input file (PyYAML parses about 1 MB/s)
BAG_LIMIT = 2048 * MiB  # bytes of one .mcap file (a bag is read into memory whole)

_KINDS = ((stat.S_ISDIR, 'a directory'), (stat.S_ISFIFO, 'a FIFO'),
          (stat.S_ISCHR, 'a character device'), (stat.S_ISBLK, 'a block device'),
          (stat.S_ISSOCK, 'a socket'))


class FileRefused(ValueError):
    """A file that is not read: missing, unreadable, not a regular file or too large."""

    def __init__(self, path: str | Path, why: str):
        self.path = str(path)
        self.why = why
        super().__init__(f'{path}: {why}')


def size_text(n: int) -> str:
    """``n`` bytes in the unit a person reads: '812 B', '3.2 KiB', '4 MiB', '2 GiB'."""
    for unit, scale in (('GiB', 1 << 30), ('MiB', MiB), ('KiB', 1 << 10)):
        if n >= scale:
            value = n / scale
            return f'{value:.0f} {unit}' if value == int(value) else f'{value:.1f} {unit}'
    return f'{n} B'


def _kind(mode):
    for test, name in _KINDS:
        if test(mode):
            return name
    return 'not a regular file'


def read_bytes(path: str | Path, limit: int, what: str = 'file') -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them.

    Parameters
    ----------
    path : str or Path
    limit : int
        Largest size accepted, bytes.
    what : str
        What the file is, for the message ('YAML file', 'bag file').

    Returns
    -------
    bytes

    Raises
    ------
    FileRefused
        When the file is missing or unreadable, not a regular file, or larger than
        ``limit`` (by its size or by what could be read from it).
    """
    path = Path(path)
    try:
        # O_NONBLOCK: opening a FIFO does not wait for a writer; fstat then refuses it.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise FileRefused(path, f'cannot be read ({exc.strerror or exc})') from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise FileRefused(path, f'is {_kind(st.st_mode)}, not a regular file')
        if st.st_size > limit:
            raise FileRefused(path, f'is {st.st_size:,} bytes, more than the '
                              f'{size_text(limit)} a {what} may have')
        chunks, total = [], 0
        while total <= limit:
            try:
                chunk = os.read(fd, min(MiB, limit + 1 - total))
            except OSError as exc:
                raise FileRefused(path, f'cannot be read ({exc.strerror or exc})') from None
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > limit:
            raise FileRefused(path, f'holds more than the {size_text(limit)} a {what} may '
                              'have')
        return b''.join(chunks)
    finally:
        os.close(fd)


def check_file(path: str | Path, limit: int, what: str = 'file') -> None:
    """Refuse ``path`` (FileRefused) unless it is a regular file of at most ``limit`` bytes.

    For files read in pieces by a library rather than whole (:func:`read_bytes`
    is better when the whole file is wanted: it also bounds what is read).
    """
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise FileRefused(path, f'cannot be read ({exc.strerror or exc})') from None
    if not stat.S_ISREG(st.st_mode):
        raise FileRefused(path, f'is {_kind(st.st_mode)}, not a regular file')
    if st.st_size > limit:
        raise FileRefused(path, f'is {st.st_size:,} bytes, more than the '
                          f'{size_text(limit)} a {what} may have')


def write_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through ``.<name>.tmp`` beside it, replaced at once.

    The parent folder is created. An ``OSError`` (a full disk) removes the
    temporary file and is raised again.
    """
    path = Path(path)
    tmp = path.with_name(f'.{path.name}.tmp')
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(text)
        tmp.replace(path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
