"""Tests of the node loop: lockstep stepping on frames, peer loss, real-time drain."""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping

import can

from hil.runtime.clock import ManualClock
from hil.runtime.loop import run_lockstep, run_realtime

PERIOD = 2_000_000


class Echo:
    """Sends frame ID 0x10+step%2 each cycle; expects the peer's frame of the same step."""

    def __init__(
        self, channel: str, tx_id: int, peer_id: int | None, steps: int, lag: int = 0
    ) -> None:
        self.lag = lag
        self.buses: Mapping[str, can.BusABC] = {
            "b": can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        }
        self.tx_id, self.peer_id, self.steps = tx_id, peer_id, steps
        self.seen: list[tuple[int, int]] = []  # (t_ns, data[0])
        self.cycles: list[int] = []

    def on_frame(self, bus: str, msg: can.Message, t_ns: int) -> None:
        self.seen.append((t_ns, msg.data[0]))

    def expected(self, step: int) -> Mapping[str, frozenset[int]]:
        if self.peer_id is None or step < self.lag:
            return {}
        return {"b": frozenset({self.peer_id})}

    def cycle(self, step: int, t_ns: int) -> None:
        self.cycles.append(t_ns)
        self.buses["b"].send(
            can.Message(arbitration_id=self.tx_id, data=[step % 256], is_extended_id=False)
        )

    def finished(self) -> bool:
        return len(self.cycles) >= self.steps


def test_lockstep_waits_for_the_peer_each_step() -> None:
    a = Echo("loop1", 0x10, 0x20, 50, lag=1)  # the "emulator": waits for b's previous step
    b = Echo("loop1", 0x20, 0x10, 50)  # the "controller": waits for a's frame of the step
    th = threading.Thread(target=run_lockstep, args=(b, PERIOD), kwargs={"timeout_s": 5.0})
    th.start()
    stats = run_lockstep(a, PERIOD, timeout_s=5.0)
    th.join(10)
    assert stats.steps == 50
    # b saw a's step-k frame in its own step k: virtual time matches exactly
    assert b.seen == [(k * PERIOD, k) for k in range(50)]
    assert a.seen == [(k * PERIOD, k - 1) for k in range(1, 50)]
    for node in (a, b):
        node.buses["b"].shutdown()


def test_lockstep_steps_on_when_the_peer_is_gone() -> None:
    b = Echo("loop2", 0x20, 0x10, 5)
    stats = run_lockstep(b, PERIOD, timeout_s=0.05, lost_timeout_s=0.01, start_timeout_s=0.05)
    assert stats.steps == 5
    assert stats.peer_lost
    assert stats.peer_timeouts == 5
    assert b.cycles == [k * PERIOD for k in range(5)]
    b.buses["b"].shutdown()


def test_realtime_uses_scheduled_times() -> None:
    node = Echo("loop3", 0x20, None, 4)
    clock = ManualClock(123)
    idle: list[int] = []
    rk = run_realtime(node, PERIOD, clock=clock, idle=[lambda: idle.append(len(node.cycles))])
    assert node.cycles == [k * PERIOD for k in range(4)]
    assert idle == [1, 2, 3, 4]  # after each cycle
    assert rk.overruns == 0
    node.buses["b"].shutdown()


def test_lockstep_waits_for_a_peer_that_is_still_starting() -> None:
    """Before the peer was ever heard, a wait lasts the start timeout, not the step timeout."""
    a = Echo("loop4", 0x10, 0x20, 3, lag=1)
    b = Echo("loop4", 0x20, 0x10, 3)

    def late_start() -> None:
        time.sleep(0.3)  # a slow import; b is what is being waited for
        run_lockstep(b, PERIOD, timeout_s=5.0)

    th = threading.Thread(target=late_start)
    th.start()
    stats = run_lockstep(a, PERIOD, timeout_s=0.01, start_timeout_s=5.0)
    th.join(10)
    assert stats.peer_timeouts == 0  # a 0.01 s step timeout alone would have given up
    assert a.seen == [(k * PERIOD, k - 1) for k in range(1, 3)]
    for node in (a, b):
        node.buses["b"].shutdown()


def test_a_lockstep_wait_ends_soon_after_stop_is_set() -> None:
    """A node told to stop (SIGTERM) while waiting for a silent peer sat out the whole
    lockstep timeout first (5 s in the VM's config: longer than the launcher's grace, so
    it was killed, its log unfinished)."""
    import threading
    import time as _time

    from hil.can.membus import MemoryNetwork
    from hil.runtime.loop import wait_for

    net = MemoryNetwork()

    class Silent:
        def __init__(self) -> None:
            self.buses = {"sensors": net.bus("sensors")}

        def on_frame(self, bus: str, msg: object, t_ns: int) -> None:
            raise AssertionError("no frame was sent")

    stop = threading.Event()
    threading.Timer(0.2, stop.set).start()
    t0 = _time.monotonic()
    assert wait_for(Silent(), {"sensors": frozenset({0x201})}, 0, 10.0, stop) is False  # type: ignore[arg-type]
    assert _time.monotonic() - t0 < 1.0
