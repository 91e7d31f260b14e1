"""system.py: what this machine lets a process use: cores, memory available (a cgroup's
limit included), address space left.

Leaf module: the bake's memory guard (inputs.py) and the mesh loader's (meshio) ask it
before they allocate, so that a job too large for the machine, a container's memory
limit or ``ulimit -v`` is refused with an estimate instead of being killed halfway.
"""

from __future__ import annotations

import os

#: Address space each worker thread reserves beyond the bake's buffers: glibc's malloc
#: arena (64 MiB on 64-bit) and its stack (8 MiB). Under RLIMIT_AS these reservations
#: count in full; without them in the estimate a 4096 bake under 1.3-1.45 GB aborted
#: ("cannot allocate memory for thread-local data", exit 127).
_THREAD_RESERVE = 72 * 2**20


def address_space_left(threads: int) -> int | None:
    """Bytes of address space this process may still map under RLIMIT_AS (``ulimit -v``),
    less what `threads` worker threads will reserve; None when there is no limit."""
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    used = 0
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmSize:"):
                    used = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError):
        pass
    return max(0, soft - used - threads * _THREAD_RESERVE)


def available_memory() -> int | None:
    """Bytes this process can still allocate: MemAvailable, or less under a cgroup (a
    container's) memory limit, which is where the OOM killer strikes; None if unknown.
    A cgroup's reclaimable page cache (inactive file pages) counts as available."""
    found = []
    for folder, limit_name, usage_name, cache_key in (
            ("/sys/fs/cgroup", "memory.max", "memory.current", "inactive_file"),  # v2
            ("/sys/fs/cgroup/memory", "memory.limit_in_bytes", "memory.usage_in_bytes",
             "total_inactive_file")):  # v1
        try:
            with open(f"{folder}/{limit_name}") as fh:
                limit = fh.read().strip()
            with open(f"{folder}/{usage_name}") as fh:
                usage = int(fh.read().strip())
        except (OSError, ValueError):
            continue
        if not limit.isdigit() or int(limit) >= 1 << 60:  # "max" or huge: no limit
            continue
        cache = 0
        try:
            with open(f"{folder}/memory.stat") as fh:
                for line in fh:
                    key, _, value = line.partition(" ")
                    if key == cache_key:
                        cache = int(value)
        except (OSError, ValueError):
            pass
        found.append(max(0, int(limit) - usage + cache))
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    found.append(int(line.split()[1]) * 1024)
                    break
    except OSError:
        pass
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            return None
    return min(found)


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity, as a container or `taskset`
    sets it), the default thread count."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)
