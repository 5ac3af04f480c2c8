"""Repair a bag cut short by a crash: a complete, indexed copy any reader opens.

A recorder killed with SIGKILL leaves an MCAP file without its summary and
footer: the project's :class:`~.reader.BagReader` reads it sequentially to its
last complete chunk, but independent readers (``rosbags``, the ``mcap`` CLI,
``ros2 bag``) refuse it. :func:`repair` reads what is complete and writes it
again through :class:`~.writer.BagWriter` — same topics, types, definitions,
offered QoS, payloads, timestamps, attachments and metadata — then puts the
repaired file in the original's place and keeps the damaged one beside it
(``<name>.mcap.damaged``). At most the last unfinished chunk is lost.
"""

import os
import shutil
import tempfile
from pathlib import Path

from .errors import BagError
from .qos import load_profiles
from .reader import BagReader, find_mcap
from .writer import BagWriter


def repair(path):
    """Repair the bag at ``path`` in place; return {'messages', 'topics', 'damaged'}.

    A bag that is already complete is left as it is (``damaged`` None).
    Raises BagError when the file is not a bag at all.
    """
    mcap_path = find_mcap(path)
    bag = BagReader(mcap_path)
    if not bag.recovered:
        return {'messages': bag.message_count, 'topics': len(bag.topics), 'damaged': None}
    bag_dir = mcap_path.parent
    with tempfile.TemporaryDirectory(dir=bag_dir) as tmp:
        out = Path(tmp) / bag_dir.name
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
            writer.close()
        repaired = writer.mcap_path
        damaged = mcap_path.with_name(mcap_path.name + '.damaged')
        os.replace(mcap_path, damaged)
        shutil.move(str(repaired), str(mcap_path))
        # metadata.yaml names the file by its name in the bag directory.
        text = (out / 'metadata.yaml').read_text(encoding='utf-8')
        text = text.replace(repaired.name, mcap_path.name)
        tmp_meta = bag_dir / 'metadata.yaml.tmp'
        tmp_meta.write_text(text, encoding='utf-8')
        tmp_meta.replace(bag_dir / 'metadata.yaml')
    check = BagReader(mcap_path)
    if check.recovered:
        raise BagError(f'{mcap_path}: repair failed (the rewritten file is still incomplete)')
    return {'messages': check.message_count, 'topics': len(check.topics),
            'damaged': str(damaged)}
