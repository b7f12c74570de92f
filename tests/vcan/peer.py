"""Child program of the vcan smoke test: send or receive a numbered frame sequence.

``python -m tests.vcan.peer recv CHANNEL COUNT`` opens a socketcan bus, prints ``READY`` and
then one ``RX <id> <data>`` line per frame of the sequence it receives, in arrival order.
``python -m tests.vcan.peer send CHANNEL COUNT`` opens a bus, prints ``READY``, waits for a
``GO`` line on stdin (so both peers can start, slowly, at the same time), sends the sequence
and prints ``SENT <count>``.  Imports python-can only (start-up is slow in the VM).
"""

from __future__ import annotations

import argparse
import socket
import sys
from typing import Final

import can

#: Identifiers of the sequence: 0x100 .. 0x13F, also the receiver's acceptance filter.
BASE_ID: Final = 0x100
ID_MASK: Final = 0x7C0
#: Longest wait for one frame, in seconds (the VM is slow, the bus is not).
RECV_TIMEOUT_S: Final = 60.0


def frame(index: int) -> can.Message:
    """Frame number `index` of the sequence: a distinct identifier, payload and length."""
    payload = index.to_bytes(2, "big") + bytes((index * 37 + k) % 256 for k in range(index % 7))
    return can.Message(arbitration_id=BASE_ID + index % 64, data=payload, is_extended_id=False)


def describe(msg: can.Message) -> str:
    """One-line form of a frame, as the receiver prints it."""
    return f"RX {msg.arbitration_id:03x} {bytes(msg.data).hex()}"


def _recv(bus: can.BusABC, count: int) -> int:
    for index in range(count):
        msg = bus.recv(timeout=RECV_TIMEOUT_S)
        if msg is None:
            print(f"TIMEOUT after {index} frames", flush=True)
            return 3
        print(describe(msg), flush=True)
    return 0


def _send(bus: can.BusABC, count: int) -> int:
    command = sys.stdin.readline().strip()
    if command != "GO":
        print(f"expected GO on stdin, got {command!r}", flush=True)
        return 2
    for index in range(count):
        bus.send(frame(index))
    print(f"SENT {count}", flush=True)
    return 0


def _room_for_all(bus: can.BusABC) -> None:
    """A receive buffer for the whole sequence: in a loaded VM the receiver may not run for
    the time the sender takes, and the kernel drops what does not fit (seen: 38 of 200 frames
    lost with the default buffer). ``SO_RCVBUFFORCE`` as root (the VM), else ``SO_RCVBUF``."""
    sock = getattr(bus, "socket", None)
    if sock is None:
        return
    for option in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if option is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, 4 << 20)
            return
        except OSError:
            continue


def main(argv: list[str] | None = None) -> int:
    """Run the peer; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m tests.vcan.peer")
    parser.add_argument("role", choices=("send", "recv"))
    parser.add_argument("channel", help="socketcan interface, e.g. vcan0")
    parser.add_argument("count", type=int, help="number of frames")
    args = parser.parse_args(argv)
    can_filters = [{"can_id": BASE_ID, "can_mask": ID_MASK, "extended": False}]
    with can.Bus(interface="socketcan", channel=args.channel, can_filters=can_filters) as bus:
        if args.role == "recv":
            _room_for_all(bus)
        print("READY", flush=True)
        if args.role == "recv":
            return _recv(bus, args.count)
        return _send(bus, args.count)


if __name__ == "__main__":
    sys.exit(main())
