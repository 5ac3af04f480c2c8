"""Repair a bag cut short by a crash: a complete, indexed copy any reader opens.

A recorder killed with SIGKILL leaves an MCAP file without its summary and
footer: the project's :class:`~.reader.BagReader` reads it sequentially to its
last complete chunk, but independent readers (``rosbags``, the ``mcap`` CLI,
``ros2 bag``) refuse it. :func:`repair` reads what is complete and writes it
again through :class:`~.writer.BagWriter` — same topics, types, definitions,
offered QoS, payloads, timestamps, attachments and metadata — then puts the
repaired file in the original's place and keeps the damaged one beside it
(``<name>.mcap.damaged``). At most the last unfinished chunk is lost.

``repair(path, output=DIR)`` writes the complete copy into the new bag directory
``DIR`` instead (another disk, when the bag's own is full) and leaves the original
as it is. A bag with no complete chunk (header only) is refused: there is nothing
to repair. A copy that cannot be written (a full disk) changes nothing: its
partial files are removed and the error says why in one line.
"""

import os
import shutil
import tempfile
from pathlib import Path

from .errors import BagError
from .qos import load_profiles
from .reader import BagReader, find_mcap
from .writer import BagWriter


def repair(path: str | Path, output: str | Path | None = None) -> dict[str, int | str | None]:
    """Repair the bag at ``path``; return {'messages', 'topics', 'damaged', 'output'}.

    In place (``output`` None) the repaired file takes the original's place and the
    damaged one is kept beside it (``damaged``). With ``output`` (a directory that
    does not exist yet, or is empty) the complete copy is written there as a bag
    directory and the original is left as it is. A bag that is already complete is
    left as it is (``damaged`` None). Raises BagError when the file is not a bag at
    all, when it holds no complete chunk (header only: nothing to repair), and when
    the copy cannot be written (a full disk): then nothing has changed.
    """
    mcap_path = find_mcap(path)
    bag = BagReader(mcap_path)
    if not bag.recovered:
        return {'messages': bag.message_count, 'topics': len(bag.topics), 'damaged': None,
                'output': None}
    if bag.message_count == 0:
        raise BagError(f'{mcap_path}: nothing to repair: no complete chunk, no message '
                       '(the recorder stopped before its first chunk was written)')
    if output is not None:
        out = Path(output)
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise BagError(f'{out}: exists already and is not an empty directory (the '
                           'repaired bag goes into a new one)')
        existed = out.is_dir()
        try:
            _write_copy(bag, out)
        except (OSError, BagError) as exc:
            if out.is_dir():  # it was empty or new: only the partial copy is in it
                for f in out.iterdir():
                    f.unlink(missing_ok=True)
                if not existed:
                    out.rmdir()
            raise BagError(f'{out}: cannot write the repaired copy '
                           f'({_reason(exc)}); {mcap_path} is unchanged') from None
        check = BagReader(out)
        return {'messages': check.message_count, 'topics': len(check.topics), 'damaged': None,
                'output': str(out)}
    bag_dir = mcap_path.parent
    try:
        with tempfile.TemporaryDirectory(dir=bag_dir) as tmp:
            out = Path(tmp) / bag_dir.name
            repaired = _write_copy(bag, out)
            damaged = mcap_path.with_name(mcap_path.name + '.damaged')
            os.replace(mcap_path, damaged)
            shutil.move(str(repaired), str(mcap_path))
            # metadata.yaml names the file by its name in the bag directory.
            text = (out / 'metadata.yaml').read_text(encoding='utf-8')
            text = text.replace(repaired.name, mcap_path.name)
            tmp_meta = bag_dir / 'metadata.yaml.tmp'
            try:
                tmp_meta.write_text(text, encoding='utf-8')
                tmp_meta.replace(bag_dir / 'metadata.yaml')
            finally:
                tmp_meta.unlink(missing_ok=True)
    except (OSError, BagError) as exc:
        if mcap_path.exists():
            raise BagError(f'{mcap_path}: cannot repair in place ({_reason(exc)}); the bag is '
                           'unchanged (free space, or write the repaired copy elsewhere with '
                           '--output DIR)') from None
        raise BagError(f'{mcap_path}: repair stopped half-way ({_reason(exc)}): the damaged '
                       f'file is {damaged}') from None
    check = BagReader(mcap_path)
    if check.recovered:
        raise BagError(f'{mcap_path}: repair failed (the rewritten file is still incomplete)')
    return {'messages': check.message_count, 'topics': len(check.topics),
            'damaged': str(damaged), 'output': None}


def _write_copy(bag, out):
    """Write what ``bag`` holds into the new bag directory ``out``; the .mcap path."""
    meta = bag.metadata
    custom = {k: v for k, v in meta.get('auv_reconfig', {}).items() if k.endswith('_file')}
    writer = BagWriter(out, custom_data=custom, fsync=True)
    try:
        for name, info in bag.topics.items():
            writer.add_topic(name, info.type, load_profiles(info.offered_qos_profiles),
                             info.serialization_format, definition=info.definition)
        for m in bag.messages():
            writer.write(m.topic, m.data, m.log_time, m.publish_time)
        for name, data in bag.attachments.items():
            writer.add_attachment(name, data, 'application/yaml'
                                  if name.endswith('.yaml') else 'application/octet-stream')
        for name, values in meta.items():
            if name != 'rosbag2':
                writer.add_metadata(name, values)
    finally:
        if writer.failure is None:
            writer.close()
    return writer.mcap_path


def _reason(exc):
    """Why a write failed, in words ('No space left on device')."""
    if isinstance(exc, OSError):
        return exc.strerror or str(exc)
    return getattr(exc, 'reason', '') or str(exc)
