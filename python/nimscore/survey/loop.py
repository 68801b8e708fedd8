"""The real-time loop: acquisition and processing overlap.

A :class:`Pinger` owns the sonar in a background thread. Give it a batch of
ping requests; it sends them one after another and hands each reply back
through a queue as soon as it arrives, so the caller processes and maps ping
``k`` while ping ``k + 1`` is already on the wire. It records how long the
caller's processing took against the time between pings (the budget).
"""

from __future__ import annotations

import datetime as dt
import logging
import queue
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from ..devices.sonar852 import Sonar852, SonarReply, SonarSettings

__all__ = ["PingRequest", "PingResultRecord", "Pinger"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PingRequest:
    """One ping to take: a train angle and the settings."""

    train_deg: int
    settings: SonarSettings
    tag: object = None


@dataclass(frozen=True)
class PingResultRecord:
    """A reply with when it was asked for and when it arrived (monotonic seconds)."""

    request: PingRequest
    reply: SonarReply
    sent: float
    received: float
    #: UTC time the reply arrived.
    utc: dt.datetime = dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)


@dataclass
class LoopStats:
    """Throughput of the loop and the share of the ping budget processing used."""

    pings: int = 0
    wall_s: float = 0.0
    processing_s: float = 0.0
    waits: int = 0  # times the consumer found no reply ready (it was ahead)
    budget: list[float] = field(default_factory=list)

    @property
    def pings_per_s(self) -> float:
        return self.pings / self.wall_s if self.wall_s else 0.0

    @property
    def budget_used(self) -> float:
        """Mean processing time per ping / mean time between pings."""
        if not self.pings or not self.wall_s:
            return 0.0
        return self.processing_s / self.wall_s


class Pinger:
    """Runs ping requests on a sonar in a background thread."""

    def __init__(self, sonar: Sonar852) -> None:
        self.sonar = sonar
        self.stats = LoopStats()

    def run(self, requests: Iterable[PingRequest]) -> Iterator[PingResultRecord]:
        """Yield each reply as it arrives; the next ping is already being taken.

        The time the caller spends between two ``next()`` calls is its
        processing time. A sonar error is re-raised here, at the next reply.
        """
        reqs = list(requests)
        q: queue.Queue[PingResultRecord | BaseException | None] = queue.Queue()
        stop = threading.Event()

        def work() -> None:
            try:
                for r in reqs:
                    if stop.is_set():
                        break
                    sent = time.monotonic()
                    reply = self.sonar.ping(r.train_deg, r.settings)
                    now = dt.datetime.now(dt.timezone.utc)
                    q.put(PingResultRecord(r, reply, sent, time.monotonic(), now))
            except BaseException as exc:  # handed to the consumer
                q.put(exc)
            finally:
                q.put(None)

        t = threading.Thread(target=work, name="pinger", daemon=True)
        start = time.monotonic()
        t.start()
        try:
            while True:
                if q.empty():
                    self.stats.waits += 1
                item = q.get()
                if item is None:
                    break
                if isinstance(item, BaseException):
                    raise item
                t0 = time.monotonic()
                yield item
                self.stats.processing_s += time.monotonic() - t0
                self.stats.pings += 1
        finally:
            stop.set()
            t.join(timeout=5.0)
            self.stats.wall_s += time.monotonic() - start
