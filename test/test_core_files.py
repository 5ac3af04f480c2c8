"""``core.files``: an input file is a regular file under its limit, or one line naming it.

Every kind a user can point the project at is tried: a regular file (read whole),
at the limit and one byte over it, a directory, a FIFO (opened without waiting
for a writer), a character device that never ends (``/dev/zero``), a missing
file, a symlink to a regular file (followed) and to ``/dev/zero`` (refused), and a
``/proc`` file that reports size 0 but holds more than the limit (the read itself
stops one byte past the limit). Each refusal is a ``FileRefused`` (a ValueError)
whose message starts with the path.
"""

import os
import time

import pytest

from auv_reconfig.core.files import FileRefused, check_file, read_bytes, size_text


def test_a_regular_file_is_read_whole_up_to_its_limit(tmp_path):
    path = tmp_path / "a.yaml"
    path.write_bytes(b"x" * 100)
    assert read_bytes(path, 100) == b"x" * 100
    check_file(path, 100)
    with pytest.raises(FileRefused, match=r"a\.yaml: is 100 bytes, more than the 99 B a "
                                          r"YAML file may have"):
        read_bytes(path, 99, "YAML file")
    with pytest.raises(FileRefused, match="100 bytes"):
        check_file(path, 99)


def test_a_symlink_to_a_regular_file_is_followed(tmp_path):
    (tmp_path / "real.yaml").write_bytes(b"a: 1\n")
    (tmp_path / "link.yaml").symlink_to(tmp_path / "real.yaml")
    assert read_bytes(tmp_path / "link.yaml", 1000) == b"a: 1\n"


@pytest.mark.parametrize("kind", ["directory", "fifo", "dev_zero", "link_to_dev_zero",
                                  "missing"])
def test_what_is_not_a_regular_file_is_refused_at_once(tmp_path, kind):
    path = tmp_path / "input"
    why = {"directory": "is a directory, not a regular file",
           "fifo": "is a FIFO, not a regular file",
           "dev_zero": "is a character device, not a regular file",
           "link_to_dev_zero": "is a character device, not a regular file",
           "missing": "cannot be read (No such file or directory)"}[kind]
    if kind == "directory":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev_zero":
        path = "/dev/zero"
    elif kind == "link_to_dev_zero":
        path.symlink_to("/dev/zero")
    t0 = time.monotonic()
    with pytest.raises(FileRefused) as info:
        read_bytes(path, 1 << 20)
    assert time.monotonic() - t0 < 1.0  # no wait for a writer, no endless read
    assert str(info.value) == f"{path}: {why}"
    assert isinstance(info.value, ValueError) and "\n" not in str(info.value)
    with pytest.raises(FileRefused, match=why.split("(")[0].strip()):
        check_file(path, 1 << 20)


def test_a_file_that_holds_more_than_its_size_says_is_cut_at_the_limit():
    path = "/proc/self/status"  # st_size 0, about a kilobyte of text
    assert os.stat(path).st_size == 0
    with pytest.raises(FileRefused, match=r"/proc/self/status: holds more than the 16 B"):
        read_bytes(path, 16)
    assert b"Name:" in read_bytes(path, 1 << 20)


@pytest.mark.parametrize(("n", "text"), [(812, "812 B"), (3277, "3.2 KiB"),
                                         (4 << 20, "4 MiB"), (2 << 30, "2 GiB")])
def test_sizes_read_as_people_read_them(n, text):
    assert size_text(n) == text
