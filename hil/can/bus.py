"""Opening the rig's CAN buses through python-can.

`open_bus` opens any python-can interface by name (``socketcan``, ``virtual``, ``pcan``,
``kvaser``, ...) with acceptance filters for exactly the frame IDs the node consumes, and
turns every failure into a one-line `BusError`. `start_periodic` wraps ``send_periodic``.
Frames with an alive counter and CRC must not be repeated unchanged: either the node packs
and sends them itself every cycle, or the periodic task re-packs them before each send with
``modifier=Packer.refresher(...)`` (see docs/can.md).
"""

from __future__ import annotations

import errno
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import can
from can.broadcastmanager import CyclicSendTaskABC

from hil.errors import BusError, ConfigError

#: Largest 11-bit identifier; larger IDs in ``receive_ids`` are 29-bit (extended).
MAX_STANDARD_ID = 0x7FF
# A send-only node receives nothing: an acceptance filter for the one extended ID the rig
# never uses (python-can treats an empty filter list as "receive everything").
_NOTHING = {"can_id": 0x1FFFFFFF, "can_mask": 0x1FFFFFFF, "extended": True}


@dataclass(frozen=True)
class BusConfig:
    """One CAN channel of a node (a ``[bus.<name>]`` table of a node's TOML config).

    Parameters
    ----------
    interface : str
        python-can interface name: ``"socketcan"``, ``"virtual"``, ``"pcan"``, ...
    channel : str
        Interface channel, e.g. ``"can0"``, ``"vcan0"`` or a virtual channel name.
    bitrate : int
        Nominal (arbitration) bit rate [bit/s].
    fd : bool
        Open as CAN FD (the frames are sent FD with bit-rate switch).
    data_bitrate : int, optional
        CAN FD data-phase bit rate [bit/s]; only with ``fd``.
    receive_own_messages : bool
        Also receive the frames this bus sends (tests, loggers).
    """

    interface: str
    channel: str
    bitrate: int = 1_000_000
    fd: bool = False
    data_bitrate: int | None = None
    receive_own_messages: bool = False

    def validate(self) -> None:
        """Raise `ConfigError` naming the field when the configuration is inconsistent."""
        if not self.interface:
            raise ConfigError("interface: must not be empty")
        if not self.channel:
            raise ConfigError("channel: must not be empty")
        if not 0 < self.bitrate <= 1_000_000:
            raise ConfigError(f"bitrate: must be in (0, 1000000] bit/s, got {self.bitrate}")
        if self.data_bitrate is not None:
            if not self.fd:
                raise ConfigError("data_bitrate: only valid with fd = true")
            if self.data_bitrate < self.bitrate:
                raise ConfigError(
                    f"data_bitrate: must be >= bitrate ({self.bitrate}), got {self.data_bitrate}"
                )

    @property
    def name(self) -> str:
        """``interface:channel``, used in messages."""
        return f"{self.interface}:{self.channel}"


def can_filters(receive_ids: Iterable[int]) -> list[dict[str, Any]]:
    """python-can acceptance filters matching exactly ``receive_ids`` (none: nothing)."""
    out: list[dict[str, Any]] = []
    for i in sorted(set(receive_ids)):
        if not 0 <= i <= 0x1FFFFFFF:
            raise BusError(f"CAN ID 0x{i:X} is out of range")
        extended = i > MAX_STANDARD_ID
        mask = 0x1FFFFFFF if extended else MAX_STANDARD_ID
        out.append({"can_id": i, "can_mask": mask, "extended": extended})
    return out or [dict(_NOTHING)]


def _describe(cfg: BusConfig, err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    code = getattr(err, "errno", None)
    if isinstance(err, PermissionError) or code in (errno.EPERM, errno.EACCES):
        hint = " (permission denied: run with the needed rights or fix the device's group)"
    elif code == errno.EAFNOSUPPORT:
        hint = " (this kernel has no SocketCAN support)"
    elif code == errno.ENODEV:
        hint = f" (no such CAN device {cfg.channel!r}; see `ip link show`)"
    else:
        hint = ""
    return f"cannot open CAN bus {cfg.name}: {text}{hint}"


#: Interfaces whose receive filters work below python-can (the frames never reach `recv`).
KERNEL_FILTERING = frozenset({"socketcan"})


def open_bus(cfg: BusConfig, receive_ids: Iterable[int]) -> can.BusABC:
    """Open the bus of ``cfg`` for a node consuming the frame IDs ``receive_ids``.

    On SocketCAN they become the socket's kernel filters (IDs up to 0x7FF matched as 11-bit
    identifiers, larger ones as 29-bit); other interfaces are opened unfiltered (see below)
    and the node ignores foreign IDs itself. The caller owns
    the bus: use it as a context manager or call ``shutdown()``.

    Raises
    ------
    ConfigError
        The configuration is inconsistent (`BusConfig.validate`).
    BusError
        Unknown interface name, missing driver or device, no permission, any other failure.
    """
    cfg.validate()
    # python-can filters in the kernel for SocketCAN only; elsewhere (pcan, kvaser with more
    # than one filter, virtual, ...) in software, inside `recv`, which then returns None for
    # a dropped frame even with frames still queued: a non-blocking drain would stop early
    # and leave the node's frames to age in the queue. There the node ignores foreign IDs
    # itself (`on_frame`), and the bus is opened unfiltered.
    filters = can_filters(receive_ids) if cfg.interface in KERNEL_FILTERING else None
    kwargs: dict[str, Any] = {
        "interface": cfg.interface,
        "channel": cfg.channel,
        "bitrate": cfg.bitrate,
        "receive_own_messages": cfg.receive_own_messages,
        "can_filters": filters,
        "ignore_config": True,
    }
    if cfg.fd:
        kwargs["fd"] = True
        if cfg.data_bitrate is not None:
            kwargs["data_bitrate"] = cfg.data_bitrate
        if cfg.interface == "virtual":
            kwargs["protocol"] = can.CanProtocol.CAN_FD
    if cfg.interface not in can.interfaces.VALID_INTERFACES:
        known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        raise BusError(f"unknown CAN interface {cfg.interface!r} (known: {known})")
    try:
        return can.Bus(**kwargs)
    except Exception as err:  # drivers raise anything (a missing Kvaser library: NameError)
        raise BusError(_describe(cfg, err)) from err


def start_periodic(
    bus: can.BusABC,
    msg: can.Message,
    period_s: float,
    *,
    modifier: Callable[[can.Message], None] | None = None,
) -> CyclicSendTaskABC:
    """Send ``msg`` every ``period_s`` seconds from python-can's broadcast manager.

    ``modifier`` is called with the message before every send (python-can's
    ``modifier_callback``); pass ``Packer.refresher(name, values)`` for frames with an alive
    counter and CRC, otherwise the receivers see COUNTER_REPEATED from the second frame on.
    Stop the task with ``task.stop()`` (``bus.shutdown()`` stops all of them).

    Raises
    ------
    BusError
        Non-positive period, or the interface refuses the task.
    """
    if not period_s > 0:
        raise BusError(f"period must be > 0 s, got {period_s}")
    try:
        return bus.send_periodic(msg, period_s, modifier_callback=modifier)
    except (can.CanError, OSError, ValueError) as err:
        raise BusError(f"cannot start periodic send of 0x{msg.arbitration_id:X}: {err}") from err
