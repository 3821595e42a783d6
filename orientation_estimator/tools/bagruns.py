"""Replay's bag plumbing: messages in runs (:func:`runs`), read and written by forked processes.

:class:`PrefetchedRuns` reads a bag in a forked process, :class:`ForkedBagWriter` writes one
in another, so that both run on another core beside the filter (only where :func:`can_fork`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .bagio import BagError, BagWriter, iter_messages, open_bag
from ..ros.batch import MAG
from ..ros.cdr import CdrError, decode_orientation

GROUND_TRUTH, OTHER = 2, 3
"""Kinds of message in a :class:`Run` besides :data:`~..ros.batch.IMU` and ``MAG``."""


@dataclass
class Run:
    """Consecutive messages of a bag, split by kind (see :func:`runs`)."""

    kinds: list[int] = field(default_factory=list)      # IMU or MAG, in bag order
    times: list[int] = field(default_factory=list)      # their log times, ns
    raws: list[bytes] = field(default_factory=list)     # their serialised messages
    gt: list[tuple[int, tuple[float, float, float, float]]] = field(default_factory=list)
    other: list[tuple[int, int, bytes]] = field(default_factory=list)  # (connection id, t, raw)
    count: int = 0                                      # messages read, all kinds


def runs(reader, connections, kinds: dict[int, int], gt_type: str | None, size: int,
         name: str = ''):
    """Yield the messages of ``connections`` as :class:`Run` s of ``size`` sensor messages.

    ``kinds`` maps a connection id to IMU, MAG, GROUND_TRUTH (decoded here as ``gt_type``:
    ``(stamp ns, q [w, x, y, z])``) or OTHER (kept raw).
    """
    run = Run()
    for c, t, raw in iter_messages(reader, connections):
        run.count += 1
        k = kinds[c.id]
        if k <= MAG:
            run.kinds.append(k)
            run.times.append(t)
            run.raws.append(raw)
            if len(run.kinds) >= size:
                yield run
                run = Run()
        elif k == GROUND_TRUTH:
            try:
                run.gt.append(decode_orientation(raw, gt_type or ''))
            except CdrError as exc:
                raise BagError(f'{name}: ground truth on {c.topic}: {exc}') from exc
        else:
            run.other.append((c.id, t, raw))
    yield run


PREFETCH_AHEAD = 16
"""Runs the reading process may be ahead of the consumer (a bound on the memory used)."""


def _read_into(path: Path, kinds: dict[int, int], gt_type: str | None, size: int,
               queue) -> None:
    """Child process of :class:`PrefetchedRuns`: queue the :func:`runs` of the bag.

    A queue, not a bare pipe: its feeder thread writes while this loop goes on reading, so the
    child stays ahead of the consumer instead of waiting for it at every pipe-full.
    """
    _ignore_sigint()
    try:
        reader = open_bag(path)
        try:
            conns = [c for c in reader.connections if c.id in kinds]
            for run in runs(reader, conns, kinds, gt_type, size, str(path)):
                queue.put(run)
            queue.put(None)
        finally:
            reader.close()
    except BaseException as exc:                   # noqa: B902 (report anything to the parent)
        queue.put(f'{exc}' if isinstance(exc, BagError) else f'{type(exc).__name__}: {exc}')
    finally:
        queue.close()
        queue.join_thread()


def _ignore_sigint() -> None:
    """In a forked child: leave Ctrl-C to the parent, which ends the children in order."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def can_fork() -> bool:
    """Whether replay may fork a reading (:class:`PrefetchedRuns`) or writing process here.

    Only where forking is safe and pays: a POSIX fork, more than one core, no other thread in
    this process (a forked child of a threaded process, e.g. one with rclpy's DDS threads, can
    deadlock), and not inside a daemonic worker (``replay --jobs``, ``tune``), which may not
    have children.
    """
    import multiprocessing
    import os
    import threading

    return ('fork' in multiprocessing.get_all_start_methods() and (os.cpu_count() or 1) > 1
            and threading.active_count() == 1
            and not multiprocessing.current_process().daemon)


class PrefetchedRuns:
    """What :func:`runs` yields, read (and the ground truth decoded) by a forked process.

    Reading a bag (file access, decompression, MCAP parsing) then runs on another core beside
    the caller's work on the messages; the child opens the same bag by itself. It is forked
    here, at construction (so before any queue of this process has a feeder thread); iterate
    once, then :meth:`close` (also on error). Use it only where :func:`can_fork`.
    """

    def __init__(self, path: Path, kinds: dict[int, int], gt_type: str | None,
                 size: int) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context('fork')
        self.path = path
        self._queue = ctx.Queue(maxsize=PREFETCH_AHEAD)
        self._proc = ctx.Process(target=_read_into,
                                 args=(path, kinds, gt_type, size, self._queue), daemon=True)
        self._proc.start()

    def __iter__(self):
        import queue as queue_mod

        while True:
            try:
                run = self._queue.get(timeout=1.0)
            except queue_mod.Empty:
                if self._proc.is_alive():
                    continue
                raise BagError(f'{self.path}: the reading process ended early '
                               f'(exit code {self._proc.exitcode})') from None
            if run is None:
                return
            if isinstance(run, str):
                raise BagError(run if run.startswith(str(self.path)) else f'{self.path}: {run}')
            yield run

    def close(self) -> None:
        """End the reading process (at once if it is still reading)."""
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join()
        self._queue.close()
        self._queue.cancel_join_thread()


def _write_from(path: Path, topics: list[tuple[str, str]], queue, result) -> None:
    """Child process of :class:`ForkedBagWriter`: write what arrives, then say how it went."""
    _ignore_sigint()
    try:
        w = BagWriter(path, topics)
        try:
            while True:
                item = queue.get()
                if item is None:
                    break
                if isinstance(item, tuple):            # write_runs: times, [(index, records)]
                    w.write_runs(*item)
                else:
                    w.write_many(item)
        finally:
            w.close()
        result.put('')
    except BaseException as exc:                   # noqa: B902 (report anything to the parent)
        result.put(f'{type(exc).__name__}: {exc}')


class ForkedBagWriter:
    """A :class:`BagWriter` in a forked process: the same file, written beside the caller.

    :meth:`write_many` sends a list of ``(topic index, log time ns, data)``; :meth:`close` waits
    for the file to be complete and raises :class:`BagError` if writing failed. Use it only
    where :func:`can_fork`.
    """

    def __init__(self, path: str | Path, topics: list[tuple[str, str]]) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context('fork')
        self.path = Path(path)
        self._queue = ctx.Queue(maxsize=PREFETCH_AHEAD)
        self._result = ctx.Queue()
        self._proc = ctx.Process(target=_write_from,
                                 args=(self.path, topics, self._queue, self._result),
                                 daemon=True)
        self._proc.start()

    def write_many(self, items: Any) -> None:
        """Queue ``items`` (``(topic index, t ns, data)``) for writing, in this order.

        Raises :class:`BagError` (from :meth:`close`) once the writing process has died.
        """
        import queue as queue_mod

        while True:
            if self._proc is None or not self._proc.is_alive():
                self.close()
                raise BagError(f'writing {self.path} failed: the writing process ended')
            try:
                self._queue.put(items, timeout=1.0)
                return
            except queue_mod.Full:
                continue

    def write_runs(self, times: list[int], streams: list[tuple[int, Any]]) -> None:
        """Write, for each time ``times[k]``, message ``k`` of every ``(topic index, records)``.

        ``records`` is a sequence of serialised messages (such as :class:`~..ros.cdr.Records`,
        one buffer: cheaper to send than a list of messages).
        """
        self.write_many((times, streams))

    def close(self) -> None:
        """Finish the file; raise :class:`BagError` if the writing process failed."""
        if self._proc is None:
            return
        proc = self._proc
        if proc.is_alive():
            try:
                self.write_many(None)                  # the end; the child closes the file
            except BagError:
                pass
        self._proc = None
        proc.join(timeout=60.0)
        if proc.is_alive():
            proc.terminate()
            proc.join()
        self._queue.close()
        # A dead child leaves its queue's pipe full: do not wait for the feeder thread then.
        if proc.exitcode != 0:
            self._queue.cancel_join_thread()
        else:
            self._queue.join_thread()
        try:
            err = self._result.get(timeout=1.0)
        except Exception:                          # noqa: B902 (queue.Empty: it died)
            err = f'exit code {proc.exitcode}'
        if err:
            raise BagError(f'writing {self.path} failed: {err}')
