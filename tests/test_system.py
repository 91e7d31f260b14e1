"""system: cores, memory and address space, each from machine figures the test sets.

The files the module reads (/proc/self/status, /proc/meminfo, the cgroup's memory files)
are served from a dict by a stand-in `open` in the module, so every figure is exact:
- `available_memory`: the smallest of MemAvailable and each cgroup's limit - usage +
  inactive file pages (v2 and v1); "max" or a huge limit is no limit; nothing readable
  falls back to sysconf.
- `address_space_left`: RLIMIT_AS - VmSize - 72 MiB a thread, never below 0; None
  without a limit.
- `available_cores`: the CPU affinity, else cpu_count.
"""

from __future__ import annotations

import io
import os
import resource

import pytest

from bakecli import system

MiB, GiB = 2**20, 2**30


@pytest.fixture
def proc_files(monkeypatch):
    """The files system.py may open: {path: text}; any other path does not exist."""
    files: dict[str, str] = {}

    def fake_open(path, *args, **kwargs):
        if str(path) not in files:
            raise FileNotFoundError(2, "No such file or directory", str(path))
        return io.StringIO(files[str(path)])

    monkeypatch.setattr(system, "open", fake_open, raising=False)
    return files


def _meminfo(kb: int) -> str:
    return f"MemTotal:       99999999 kB\nMemFree:  1 kB\nMemAvailable:   {kb} kB\nBuffers: 1 kB\n"


def test_memavailable_without_a_cgroup_limit(proc_files):
    proc_files["/proc/meminfo"] = _meminfo(4 * 1024 * 1024)
    proc_files["/sys/fs/cgroup/memory.max"] = "max\n"
    proc_files["/sys/fs/cgroup/memory.current"] = "12345\n"
    assert system.available_memory() == 4 * GiB


def test_a_cgroup_v2_limit_counts_its_inactive_file_pages(proc_files):
    proc_files["/proc/meminfo"] = _meminfo(8 * 1024 * 1024)
    proc_files["/sys/fs/cgroup/memory.max"] = f"{GiB}\n"
    proc_files["/sys/fs/cgroup/memory.current"] = f"{600 * MiB}\n"
    proc_files["/sys/fs/cgroup/memory.stat"] = (f"anon 1\nfile 2\nactive_file {50 * MiB}\n"
                                                f"inactive_file {100 * MiB}\nslab 3\n")
    assert system.available_memory() == GiB - 600 * MiB + 100 * MiB
    del proc_files["/sys/fs/cgroup/memory.stat"]  # unreadable stat: no cache counted
    assert system.available_memory() == GiB - 600 * MiB


def test_a_cgroup_v1_limit(proc_files):
    proc_files["/proc/meminfo"] = _meminfo(8 * 1024 * 1024)
    folder = "/sys/fs/cgroup/memory"
    proc_files[f"{folder}/memory.limit_in_bytes"] = f"{2 * GiB}\n"
    proc_files[f"{folder}/memory.usage_in_bytes"] = f"{GiB}\n"
    proc_files[f"{folder}/memory.stat"] = (f"inactive_file {7 * MiB}\n"
                                           f"total_inactive_file {200 * MiB}\n")
    assert system.available_memory() == GiB + 200 * MiB


def test_memavailable_below_the_cgroup_limit_wins(proc_files):
    proc_files["/proc/meminfo"] = _meminfo(300 * 1024)
    proc_files["/sys/fs/cgroup/memory.max"] = f"{GiB}\n"
    proc_files["/sys/fs/cgroup/memory.current"] = "0\n"
    assert system.available_memory() == 300 * MiB


def test_a_cgroup_over_its_limit_has_nothing_left(proc_files):
    proc_files["/proc/meminfo"] = _meminfo(8 * 1024 * 1024)
    proc_files["/sys/fs/cgroup/memory.max"] = f"{GiB}\n"
    proc_files["/sys/fs/cgroup/memory.current"] = f"{2 * GiB}\n"
    assert system.available_memory() == 0


def test_a_huge_cgroup_limit_is_no_limit(proc_files, monkeypatch):
    """A limit of 2^60 or more is no limit: without MemAvailable the figure is sysconf's."""
    monkeypatch.setattr(system.os, "sysconf",
                        lambda name: {"SC_AVPHYS_PAGES": 256, "SC_PAGE_SIZE": 4096}[name])
    proc_files["/sys/fs/cgroup/memory.max"] = f"{1 << 62}\n"
    proc_files["/sys/fs/cgroup/memory.current"] = f"{1 << 61}\n"
    assert system.available_memory() == MiB
    proc_files["/proc/meminfo"] = _meminfo(2048)
    assert system.available_memory() == 2 * MiB


def test_nothing_readable_falls_back_to_sysconf(proc_files, monkeypatch):
    monkeypatch.setattr(system.os, "sysconf",
                        lambda name: {"SC_AVPHYS_PAGES": 1000, "SC_PAGE_SIZE": 4096}[name])
    assert system.available_memory() == 4096 * 1000


def test_address_space_left_under_a_limit(proc_files, monkeypatch):
    soft = 4 * GiB
    monkeypatch.setattr(resource, "getrlimit", lambda which: (soft, resource.RLIM_INFINITY))
    proc_files["/proc/self/status"] = ("Name: python\nVmPeak: 9 kB\nVmSize:  204800 kB\n"
                                       "VmRSS: 1 kB\n")
    assert system.address_space_left(0) == soft - 200 * MiB
    assert system.address_space_left(3) == soft - 200 * MiB - 3 * 72 * MiB
    assert system.address_space_left(100) == 0  # never below nothing
    del proc_files["/proc/self/status"]  # VmSize unknown: nothing counted as used
    assert system.address_space_left(1) == soft - 72 * MiB


def test_no_address_space_limit(monkeypatch):
    monkeypatch.setattr(resource, "getrlimit",
                        lambda which: (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
    assert system.address_space_left(8) is None


def test_available_cores_is_the_affinity(monkeypatch):
    assert system.available_cores() == len(os.sched_getaffinity(0))
    monkeypatch.setattr(system.os, "sched_getaffinity", lambda pid: {0, 3, 5})
    assert system.available_cores() == 3

    def no_affinity(pid):
        raise OSError("not here")

    monkeypatch.setattr(system.os, "sched_getaffinity", no_affinity)
    monkeypatch.setattr(system.os, "cpu_count", lambda: 6)
    assert system.available_cores() == 6
    monkeypatch.setattr(system.os, "cpu_count", lambda: None)
    assert system.available_cores() == 1
