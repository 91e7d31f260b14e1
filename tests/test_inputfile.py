"""inputfile: a regular file up to its cap passes with its size; everything else is
refused at once, naming the file: missing, a folder, a FIFO (without waiting for a
writer), a device, a socket, one byte over the cap (a sparse file: no disk used)."""

from __future__ import annotations

import os
import socket
import threading

import pytest

from bakecli.errors import InputError
from bakecli.inputfile import MAX_IMAGE_BYTES, MAX_TOML_BYTES, check_regular_file


def test_a_regular_file_passes_with_its_size(tmp_path):
    p = tmp_path / "a.toml"
    p.write_bytes(b"x" * 123)
    assert check_regular_file(p, "config file", 1000) == 123
    assert check_regular_file(str(p), "config file", 123) == 123  # at the cap
    (tmp_path / "empty.toml").write_bytes(b"")
    assert check_regular_file(tmp_path / "empty.toml", "config file", 0) == 0


def test_one_byte_over_the_cap_is_refused(tmp_path):
    p = tmp_path / "a.toml"
    p.write_bytes(b"x" * 124)
    with pytest.raises(InputError, match=r"a\.toml: config file is 0 MiB, over the 0 MiB"):
        check_regular_file(p, "config file", 123)


@pytest.mark.parametrize("cap, what", [(MAX_TOML_BYTES, "manifest"), (MAX_IMAGE_BYTES, "image")])
def test_the_caps_of_each_kind(tmp_path, cap, what):
    p = tmp_path / "big"
    with open(p, "wb") as f:
        f.truncate(cap)  # sparse
    assert check_regular_file(p, what, cap) == cap
    with open(p, "wb") as f:
        f.truncate(cap + 1)
    with pytest.raises(InputError) as info:
        check_regular_file(p, what, cap)
    mib = f"{cap / 2**20:,.0f}"
    assert str(info.value) == f"{p}: {what} is {mib} MiB, over the {mib} MiB a {what} may be"
    assert info.value.path == str(p)


def test_a_symlink_to_a_regular_file_is_that_file(tmp_path):
    (tmp_path / "real.png").write_bytes(b"12345")
    os.symlink(tmp_path / "real.png", tmp_path / "link.png")
    assert check_regular_file(tmp_path / "link.png", "image", 10) == 5


def test_missing_and_folders_are_refused(tmp_path):
    with pytest.raises(InputError, match=r"nope\.png: image does not exist$"):
        check_regular_file(tmp_path / "nope.png", "image", 10)
    with pytest.raises(InputError, match=r": is a directory, not a config file$"):
        check_regular_file(tmp_path, "config file", 10)


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    result = []

    def check():
        try:
            check_regular_file(fifo, "config file", 10)
        except InputError as exc:
            result.append(str(exc))

    t = threading.Thread(target=check, daemon=True)
    t.start()
    t.join(10)
    if t.is_alive():  # blocked in open(2): release it so the test run goes on
        with open(fifo, "wb"):
            pass
        t.join(10)
        pytest.fail("check_regular_file waited for a writer on a FIFO")
    assert result == [f"{fifo}: config file is not a regular file (a FIFO); reading it could "
                      "block or never end"]


@pytest.mark.parametrize("device", ["/dev/null", "/dev/zero"])
def test_a_device_is_refused(device):
    if not os.path.exists(device):
        pytest.skip(f"no {device}")
    with pytest.raises(InputError, match=r"image is not a regular file \(a device\)"):
        check_regular_file(device, "image", MAX_IMAGE_BYTES)


def test_a_socket_is_refused(tmp_path):
    path = tmp_path / "s.png"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.bind(str(path))
        with pytest.raises(InputError) as info:
            check_regular_file(path, "image", 10)
    finally:
        sock.close()
    assert str(info.value).startswith(f"{path}: ")
    # open(2) of a socket fails (ENXIO) on Linux; a system that opens it gets the fstat check
    assert ("cannot read image" in str(info.value)
            or "not a regular file (a socket)" in str(info.value))
