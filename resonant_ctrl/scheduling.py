"""
Real-time scheduling for the critical processes, as ros2_control's controller_manager does it.

:func:`enter_realtime` puts every thread of the calling process (the executor's and the
middleware's receive threads: a state is only as early as the thread that delivers it) on
``SCHED_FIFO`` at a priority, locks the process memory (``mlockall``: no page fault in the
loop), optionally pins it to CPUs, and takes Python's garbage collector out of the loop:
whatever start-up built is frozen out of the collector's reach (``gc.freeze``) and the
automatic collection is switched off; :func:`collect_garbage` collects the young generations
where the caller chooses (a 1 Hz timer). Each step that the OS refuses falls back to normal
scheduling and is reported, never raised: ``EPERM`` without ``CAP_SYS_NICE`` or an ``rtprio``
limit (``ulimit -r``; ``@realtime - rtprio 99`` in /etc/security/limits.conf, or
``docker run --cap-add=sys_nice --ulimit rtprio=99``), ``ENOMEM`` for a ``memlock`` limit.

The nodes never busy-wait (they block in the executor's wait), so a FIFO thread does not starve
the machine; the kernel keeps 5 % of each CPU for the other tasks anyway
(``/proc/sys/kernel/sched_rt_runtime_us``).

No rclpy here.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from dataclasses import dataclass, field
import errno
import gc
import os
import re
import threading
import time
from typing import Sequence

_MCL_CURRENT = 1
_MCL_FUTURE = 2
#: Linux >= 4.4: lock pages when they are first touched instead of populating every mapping
#: at once (MCL_FUTURE alone faults in each new mapping whole: measured here, 0.5 s stalls of
#: the whole graph when the middleware maps its buffers).
_MCL_ONFAULT = 4


@dataclass
class RealtimeStatus:
    """What the process got: each field says what was asked and what the OS gave."""

    #: ``SCHED_FIFO <priority>`` or ``SCHED_OTHER``.
    scheduling: str = 'SCHED_OTHER'
    #: Threads that got the policy, of those in the process.
    threads: str = ''
    #: Nice value of the threads (0: unchanged).
    nice: int = 0
    memory_locked: bool = False
    #: CPUs the process may run on.
    cpus: tuple[int, ...] = ()
    gc_frozen: int = 0
    #: One line per request the OS refused.
    refused: list[str] = field(default_factory=list)
    #: Garbage collections run by :func:`collect_garbage` and the longest [s].
    collections: int = 0
    collection_max_s: float = 0.0

    def summary(self) -> str:
        """Return one line for logs and run headers."""
        parts = [self.scheduling + (f' ({self.threads} threads)' if self.threads else ''),
                 f'nice {self.nice}' if self.nice else '',
                 'memory locked' if self.memory_locked else 'memory not locked',
                 f'cpus {",".join(map(str, self.cpus))}' if self.cpus else '',
                 f'gc frozen ({self.gc_frozen} objects), automatic gc off'
                 if self.gc_frozen else 'gc automatic']
        return ', '.join(p for p in parts if p)

    def values(self) -> dict[str, str]:
        """Return the status as /diagnostics key-values."""
        return {'scheduling': self.scheduling, 'memory_locked': str(self.memory_locked),
                'cpus': ','.join(map(str, self.cpus)),
                'gc_collections': str(self.collections),
                'gc_collection_max_s': f'{self.collection_max_s:.6f}'}


def _threads() -> list[int]:
    try:
        return sorted(int(tid) for tid in os.listdir('/proc/self/task'))
    except OSError:
        return [0]


def _thread_name(tid: int) -> str:
    try:
        with open(f'/proc/self/task/{tid}/comm', encoding='utf-8') as comm:
            return comm.read().strip()
    except OSError:
        return ''


#: Which threads :func:`set_fifo` gives the policy: every thread of the process; the loop's
#: thread (the caller's) and the middleware's receive threads of user data; the loop's only;
#: the middleware's own threads (Fast DDS's ``dds.*``: receive, event, send, discovery).
THREAD_SETS = ('all', 'loop', 'main', 'middleware')
#: Fast DDS's port numbers (RTPS 2.x 9.6.1.1): port = PB + DG domain + offset, offset 0 and 1
#: the multicast discovery and user ports, 10 + 2 p and 11 + 2 p participant p's unicast ones.
_PORT_BASE, _DOMAIN_GAIN = 7400, 250
_RECEIVE = re.compile(r'dds\.(udp|shm)\.(\d+)$')


def is_user_data_receiver(name: str, domain_id: int) -> bool:
    """
    Return whether a thread named ``name`` receives user data (not discovery) in ``domain_id``.

    Fast DDS names each receive thread after its transport and port (``dds.udp.7661``,
    ``dds.shm.7661``); discovery (metatraffic) ports have even offsets, user-data ports odd
    ones, from the domain's base port. The event, asynchronous-send, discovery-server,
    watchdog and logging threads do not match.
    """
    match = _RECEIVE.match(name)
    if match is None:
        return False
    offset = int(match.group(2)) - _PORT_BASE - _DOMAIN_GAIN * domain_id
    return 0 <= offset < _DOMAIN_GAIN and offset % 2 == 1


def _domain_id() -> int:
    try:
        return int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    except ValueError:
        return 0


def select_threads(which: str) -> list[int]:
    """
    Return the native ids of this process's threads in the set ``which`` (:data:`THREAD_SETS`).

    ``loop``: the calling thread (the one that spins the loop's executor) and the receive
    threads of user data (:func:`is_user_data_receiver`): the two a state crosses on its way
    into the loop. Discovery, the middleware's event thread and every helper stay on normal
    scheduling, as ros2_control keeps everything but its update thread there.
    ``middleware``: every thread Fast DDS started (named ``dds.*``), none of Python's.

    Raises
    ------
    ValueError
        If ``which`` is not one of :data:`THREAD_SETS`.

    """
    if which not in THREAD_SETS:
        raise ValueError(f'threads = {which!r} is invalid: must be one of '
                         f'{", ".join(THREAD_SETS)}')
    threads = _threads()
    if which == 'all':
        return threads
    own = threading.get_native_id()
    if which == 'main':
        return [own]
    if which == 'middleware':
        return [tid for tid in threads if _thread_name(tid).startswith('dds.')]
    domain = _domain_id()
    return [tid for tid in threads
            if tid == own or is_user_data_receiver(_thread_name(tid), domain)]


def set_fifo(priority: int, which: str = 'all', others: int = 0) -> tuple[int, int, str]:
    """
    Put the threads ``which`` of this process (:func:`select_threads`) on ``SCHED_FIFO``.

    ``others`` > 0 puts every other thread on ``SCHED_FIFO`` at that (lower) priority: the
    middleware's discovery and event threads and the executor then still preempt normal
    load, so a lock or the GIL that one of them holds is never held for long by a thread
    that normal processes keep off the CPU (the loop waiting on it), while the loop thread
    preempts them all.

    Returns
    -------
    tuple[int, int, str]
        Threads changed, threads in the process, and the error of the first refusal ('').

    """
    if not hasattr(os, 'sched_setscheduler'):
        return 0, 1, 'sched_setscheduler is not available on this platform'
    total = len(_threads())
    done = 0
    error = ''
    chosen = select_threads(which)
    plan = [(tid, priority) for tid in chosen]
    if others:
        plan += [(tid, others) for tid in _threads() if tid not in chosen]
    for tid, level in plan:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(level))
            done += 1
        except OSError as exc:
            if exc.errno == errno.ESRCH:  # the thread ended meanwhile
                continue
            error = error or (exc.strerror or str(exc))
    return done, total, error


def set_nice(nice: int) -> str:
    """Give every thread of this process the nice value ``nice``; return '' or the refusal."""
    for tid in _threads():
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        except OSError as exc:
            if exc.errno != errno.ESRCH:
                return exc.strerror or str(exc)
    return ''


def lock_memory() -> str:
    """Lock the current and future memory of the process; return '' or the OS's refusal."""
    name = ctypes.util.find_library('c')
    try:
        libc = ctypes.CDLL(name, use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) != 0:
            return os.strerror(ctypes.get_errno())
    except (OSError, AttributeError) as exc:
        return str(exc)
    return ''


def enter_realtime(priority: int, lock: bool = True, cpus: Sequence[int] = (),
                   freeze_gc: bool = True, threads: str = 'all', nice: int = 0,
                   others: int = 0) -> RealtimeStatus:
    """
    Apply real-time scheduling to this process; what the OS refuses is reported, not raised.

    Parameters
    ----------
    priority
        ``SCHED_FIFO`` priority 1..99 of the threads ``threads``; 0 leaves the scheduling
        alone.
    lock
        Lock the memory (``mlockall(MCL_CURRENT | MCL_FUTURE)``).
    cpus
        CPUs to pin the process to; empty leaves the affinity alone.
    freeze_gc
        Freeze what exists (``gc.freeze``) and switch the automatic collection off; the
        caller then runs :func:`collect_garbage` outside its critical path.
    threads
        Which threads get the priority (:func:`select_threads`).
    others
        ``SCHED_FIFO`` priority of the threads not in ``threads`` (0: normal scheduling).
    nice
        The nice value of every thread (those on ``SCHED_FIFO`` too, where it has no effect):
        below 0 a larger share of the CPU against other normal processes; 0 leaves it alone.

    Returns
    -------
    RealtimeStatus
        What was granted and what was refused.

    """
    status = RealtimeStatus()
    if nice:
        error = set_nice(nice)
        status.nice = 0 if error else nice
        if error:
            status.refused.append(f'nice {nice} refused ({error}): needs CAP_SYS_NICE or an '
                                  'RLIMIT_NICE limit')
    if priority:
        done, total, error = set_fifo(priority, threads, others)
        if done:
            status.scheduling = f'SCHED_FIFO {priority}' + (f', others {others}' if others
                                                            else '')
            status.threads = f'{done} of {total}'
        if error:
            status.refused.append(f'SCHED_FIFO {priority} refused ({error}): needs '
                                  'CAP_SYS_NICE or an rtprio limit (docs/performance.md)')
    if lock:
        error = lock_memory()
        status.memory_locked = not error
        if error:
            status.refused.append(f'mlockall refused ({error}): raise the memlock limit')
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
            for tid in _threads():
                try:
                    os.sched_setaffinity(tid, set(cpus))
                except OSError:
                    pass
        except (OSError, ValueError) as exc:
            status.refused.append(f'CPU affinity {list(cpus)} refused ({exc})')
    if hasattr(os, 'sched_getaffinity'):
        status.cpus = tuple(sorted(os.sched_getaffinity(0)))
    if freeze_gc:
        gc.collect()
        gc.freeze()
        gc.disable()
        status.gc_frozen = gc.get_freeze_count()
    return status


def collect_garbage(status: RealtimeStatus) -> float:
    """Collect generations 0 and 1 (when automatic collection is off); return the time [s]."""
    if gc.isenabled():
        return 0.0
    start = time.perf_counter()
    gc.collect(1)
    elapsed = time.perf_counter() - start
    status.collections += 1
    status.collection_max_s = max(status.collection_max_s, elapsed)
    return elapsed


def parse_cpus(text: str) -> tuple[int, ...]:
    """
    Return the CPUs of a ``cpus`` parameter (``'1'``, ``'0,1'``; ``''`` = none).

    Raises
    ------
    ValueError
        If an entry is not a CPU number of this machine.

    """
    if not text.strip():
        return ()
    count = os.cpu_count() or 1
    cpus = []
    for item in text.split(','):
        item = item.strip()
        if not item.isdigit() or int(item) >= count:
            raise ValueError(f'cpus = {text!r} is invalid: must be comma-separated CPU numbers '
                             f'0..{count - 1}, or empty for any')
        cpus.append(int(item))
    return tuple(cpus)
