"""``hil dbc``: check the DBC files, compute the bus load, print the frame tables of docs/can.md.

``hil dbc check [FILES...]`` prints one line per rule violation (exit 1 on any); with
``--nodes`` also one per message, signal or value-table code the controller and the emulator
need that the files' buses lack (`hil.can.contract.NODE_CONTRACT`);
``hil dbc busload`` prints the worst-case load per bus (exit 1 above ``--limit``);
``hil dbc doc`` prints the markdown frame tables, ``hil dbc doc --update docs/can.md``
rewrites the generated blocks of that file.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path

from cantools.database.can import Database, Message

from hil.can.busload import (
    DEFAULT_BITRATE,
    DEFAULT_DATA_BITRATE,
    DEFAULT_RATE_HZ,
    LOAD_LIMIT,
    BusLoad,
    bus_load,
)
from hil.can.database import BUS_NAMES, check_files, frame_spec, load_bus, shipped_files
from hil.errors import ConfigError


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil dbc`` and its subcommands."""
    p = sub.add_parser("dbc", help="check the DBC files, bus load, frame tables (docs/can.md)")
    dsub = p.add_subparsers(title="dbc commands", metavar="DBC_COMMAND", parser_class=type(p))
    dsub.required = True

    c = dsub.add_parser("check", help="list rule violations of DBC files (exit 1 on any)")
    c.add_argument("files", nargs="*", metavar="FILE", help="DBC files (default: shipped files)")
    c.add_argument(
        "--nodes",
        action="store_true",
        help="also check that each bus the files belong to (BusName) has every message, "
        "signal, unit and value-table code the controller and emulator use",
    )
    c.set_defaults(func=_run_check)

    b = dsub.add_parser("busload", help="worst-case load per bus at a control-loop rate")
    b.add_argument(
        "--rate",
        type=float,
        default=DEFAULT_RATE_HZ,
        metavar="HZ",
        help=f"control-loop rate [Hz] (default {DEFAULT_RATE_HZ:g})",
    )
    b.add_argument("--fd", action="store_true", help="CAN FD frames with bit-rate switch")
    b.add_argument(
        "--bitrate",
        type=int,
        default=DEFAULT_BITRATE,
        metavar="BIT_S",
        help=f"nominal bit rate [bit/s] (default {DEFAULT_BITRATE})",
    )
    b.add_argument(
        "--data-bitrate",
        type=int,
        default=DEFAULT_DATA_BITRATE,
        metavar="BIT_S",
        help=f"CAN FD data bit rate [bit/s] (default {DEFAULT_DATA_BITRATE})",
    )
    b.add_argument(
        "--one-channel", action="store_true", help="both buses on one channel (ESTOP counted once)"
    )
    b.add_argument(
        "--limit",
        type=float,
        default=LOAD_LIMIT * 100,
        metavar="PERCENT",
        help=f"exit 1 when a bus exceeds this load [%%] (default {LOAD_LIMIT * 100:g} %%)",
    )
    fmt = b.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="print JSON")
    fmt.add_argument("--markdown", action="store_true", help="print markdown tables")
    fmt.add_argument(
        "--scenarios",
        action="store_true",
        help="markdown summary of the loop-rate / channel / FD options",
    )
    b.set_defaults(func=_run_busload)

    d = dsub.add_parser("doc", help="markdown frame tables of the shipped DBC files")
    d.add_argument("--update", metavar="MD", help="rewrite the generated blocks of this file")
    d.set_defaults(func=_run_doc)


# ---------------------------------------------------------------------------------- check


def _run_check(args: argparse.Namespace) -> int:
    files = [Path(f) for f in args.files] or shipped_files()
    violations = check_files(files, nodes=args.nodes)
    for v in violations:
        print(v)
    if violations:
        return 1
    nodes = ", nothing the nodes need is missing" if args.nodes else ""
    print(f"ok: {len(files)} file(s), no rule violations{nodes}")
    return 0


# -------------------------------------------------------------------------------- busload


@functools.cache
def _databases() -> dict[str, Database]:
    """The shipped buses, loaded and checked once per process."""
    return {name: load_bus(name) for name in BUS_NAMES}


def _loads(
    rate_hz: float, *, fd: bool, bitrate: int, data_bitrate: int, one_channel: bool
) -> list[BusLoad]:
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"--rate: must be a finite rate > 0 Hz, got {rate_hz:g}")
    if bitrate <= 0 or data_bitrate <= 0:
        raise ConfigError("--bitrate/--data-bitrate: must be > 0 bit/s")
    dbs = _databases()
    groups = (
        {"+".join(dbs): list(dbs.values())} if one_channel else {n: [d] for n, d in dbs.items()}
    )
    return [
        bus_load(
            group,
            rate_hz,
            name=name,
            bitrate=bitrate,
            fd=fd,
            data_bitrate=data_bitrate if fd else None,
        )
        for name, group in groups.items()
    ]


def _mode(load: BusLoad) -> str:
    if load.fd:
        return f"CAN FD {load.bitrate / 1e6:g}/{(load.data_bitrate or 0) / 1e6:g} Mbit/s"
    return f"classic CAN {load.bitrate / 1e6:g} Mbit/s"


def busload_markdown(loads: Sequence[BusLoad]) -> str:
    """Markdown table per bus: message, ID, DLC, period, frames/s, bits, bits/s, load."""
    out: list[str] = []
    for load in loads:
        out.append(
            f"Bus **{load.name}**, {_mode(load)}, loop {load.rate_hz:g} Hz, worst-case stuffing:"
        )
        out.append("")
        out.append("| message | ID | DLC | period [ms] | frames/s | bits/frame | bit/s | load |")
        out.append("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
        for m in load.messages:
            out.append(
                f"| {m.name} | 0x{m.frame_id:03X} | {m.dlc} | {m.period_s * 1e3:g} | "
                f"{m.frames_per_s:.0f} | {m.bits} | {m.bits_per_s:.0f} | {m.load:.2%} |"
            )
        out.append(
            f"| **total** | | | | {load.frames_per_s:.0f} | | {load.bits_per_s:.0f} | "
            f"**{load.load:.2%}** |"
        )
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def scenarios_markdown() -> str:
    """Markdown summary: worst-case load of each bus for the loop-rate / channel options."""
    rows = [
        ("classic", 500.0, False, DEFAULT_DATA_BITRATE, False),
        ("classic", 1000.0, False, DEFAULT_DATA_BITRATE, False),
        ("classic", 500.0, False, DEFAULT_DATA_BITRATE, True),
        ("FD 2 Mbit/s", 1000.0, True, 2_000_000, True),
        ("FD 5 Mbit/s", 1000.0, True, 5_000_000, True),
        ("FD 8 Mbit/s", 1000.0, True, 8_000_000, True),
        ("FD 2 Mbit/s", 1000.0, True, 2_000_000, False),
        ("FD 5 Mbit/s", 1000.0, True, 5_000_000, False),
        ("FD 5 Mbit/s", 500.0, True, 5_000_000, True),
    ]
    out = [
        "| frames | loop | channels | load per channel | within 50 % |",
        "| --- | ---: | --- | --- | --- |",
    ]
    for label, rate, fd, data_bitrate, one in rows:
        loads = _loads(
            rate, fd=fd, bitrate=DEFAULT_BITRATE, data_bitrate=data_bitrate, one_channel=one
        )
        text = ", ".join(f"{x.name} {x.load:.1%}" for x in loads)
        ok = "yes" if all(x.load <= LOAD_LIMIT for x in loads) else "no"
        channels = "1 (both buses)" if one else "2"
        out.append(f"| {label} | {rate:g} Hz | {channels} | {text} | {ok} |")
    return "\n".join(out) + "\n"


def _run_busload(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.limit) and args.limit > 0):
        raise ConfigError(f"--limit: must be a load > 0 %, got {args.limit:g}")
    if args.scenarios:
        print(scenarios_markdown(), end="")
        return 0
    loads = _loads(
        args.rate,
        fd=args.fd,
        bitrate=args.bitrate,
        data_bitrate=args.data_bitrate,
        one_channel=args.one_channel,
    )
    if args.json:
        print(json.dumps([_load_json(x) for x in loads], indent=2))
    elif args.markdown:
        print(busload_markdown(loads), end="")
    else:
        for load in loads:
            print(f"bus {load.name}: {_mode(load)}, loop {load.rate_hz:g} Hz")
            print(
                f"  {'message':16s} {'ID':>5s} {'DLC':>3s} {'period/ms':>9s} "
                f"{'frames/s':>8s} {'bits':>5s} {'bit/s':>9s} {'load':>7s}"
            )
            for m in load.messages:
                print(
                    f"  {m.name:16s} 0x{m.frame_id:03X} {m.dlc:3d} {m.period_s * 1e3:9g} "
                    f"{m.frames_per_s:8.0f} {m.bits:5d} {m.bits_per_s:9.0f} {m.load:7.2%}"
                )
            print(
                f"  {'total':16s} {'':5s} {'':3s} {'':9s} {load.frames_per_s:8.0f} {'':5s} "
                f"{load.bits_per_s:9.0f} {load.load:7.2%}"
            )
    over = [x for x in loads if x.load * 100 > args.limit]
    for x in over:
        print(f"bus {x.name}: load {x.load:.2%} exceeds the limit {args.limit:g} %")
    return 1 if over else 0


def _load_json(load: BusLoad) -> dict[str, object]:
    return {
        "bus": load.name,
        "rate_hz": load.rate_hz,
        "bitrate": load.bitrate,
        "fd": load.fd,
        "data_bitrate": load.data_bitrate,
        "frames_per_s": load.frames_per_s,
        "bits_per_s": load.bits_per_s,
        "load": load.load,
        "messages": [
            {
                "name": m.name,
                "frame_id": m.frame_id,
                "dlc": m.dlc,
                "period_s": m.period_s,
                "frames_per_s": m.frames_per_s,
                "bits": m.bits,
                "bits_per_s": m.bits_per_s,
                "load": m.load,
            }
            for m in load.messages
        ],
    }


# ------------------------------------------------------------------------------------ doc


def _range(lo: float | None, hi: float | None) -> str:
    if lo is None or hi is None:
        return ""
    return f"{lo:g} .. {hi:g}"


def _signature(m: Message) -> tuple[object, ...]:
    return tuple(
        (
            s.name,
            s.start,
            s.length,
            s.byte_order,
            s.is_signed,
            s.scale,
            s.offset,
            s.minimum,
            s.maximum,
            s.unit,
            tuple((k, str(v)) for k, v in (s.choices or {}).items()),
        )
        for s in m.signals
    )


def _layout_groups(db: Database) -> list[tuple[str, Message]]:
    """Messages with equal layouts named ``X_1``..``X_n`` collapse to ``X_1..n``."""
    groups: dict[tuple[str, tuple[object, ...]], list[Message]] = {}
    for m in db.messages:
        match = re.fullmatch(r"(.*_)(\d+)", m.name)
        stem = match.group(1) if match else m.name
        groups.setdefault((stem, _signature(m)), []).append(m)
    out: list[tuple[str, Message]] = []
    for (stem, _), members in groups.items():
        if len(members) == 1:
            out.append((members[0].name, members[0]))
        else:
            first, last = members[0].name[len(stem) :], members[-1].name[len(stem) :]
            out.append((f"{stem}{first}..{last}", members[0]))
    return out


def frame_tables_markdown(dbs: dict[str, Database]) -> str:
    """Markdown tables of the buses' frames and signals (the source of docs/can.md)."""
    out: list[str] = []
    for bus, db in dbs.items():
        out.append(f"### Bus `{bus}`")
        out.append("")
        out.append("| frame | ID | DLC | period | sender | receivers | E2E data ID |")
        out.append("| --- | --- | ---: | --- | --- | --- | --- |")
        for m in db.messages:
            spec = frame_spec(db, m)
            period = f"{(spec.cycle_time_s or 0) * 1e3:g} ms"
            if spec.loop_synchronous:
                period += " (loop)"
            e2e = f"0x{spec.e2e_data_id:02X}" if spec.protected else "none"
            out.append(
                f"| {m.name} | 0x{m.frame_id:03X} | {m.length} | {period} | "
                f"{', '.join(spec.senders)} | {', '.join(spec.receivers)} | {e2e} |"
            )
        out.append("")
        out.append("| frame | signal | bits | type | resolution | unit | range | values |")
        out.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for label, m in _layout_groups(db):
            for s in m.signals:
                bits = f"{s.start}+{s.length}" if s.length > 1 else f"{s.start}"
                kind = ("int" if s.is_signed else "uint") + str(s.length)
                if s.byte_order == "big_endian":
                    kind += " BE"
                choices = ", ".join(f"{k} {v}" for k, v in (s.choices or {}).items())
                res = f"{s.scale:g}" + (f" (offset {s.offset:g})" if s.offset else "")
                out.append(
                    f"| {label} | {s.name} | {bits} | {kind} | {res} | {s.unit or ''} | "
                    f"{_range(s.minimum, s.maximum)} | {choices} |"
                )
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _blocks() -> dict[str, str]:
    """The generated blocks of docs/can.md: command -> markdown."""
    dbs = _databases()
    default = _loads(
        DEFAULT_RATE_HZ,
        fd=False,
        bitrate=DEFAULT_BITRATE,
        data_bitrate=DEFAULT_DATA_BITRATE,
        one_channel=False,
    )
    return {
        "hil dbc doc": frame_tables_markdown(dbs),
        "hil dbc busload --markdown": busload_markdown(default),
        "hil dbc busload --scenarios": scenarios_markdown(),
    }


def _splice(m: re.Match[str], body: str) -> str:
    return m.group(1) + body + m.group(2)


def update_markdown(text: str, blocks: dict[str, str]) -> str:
    """Replace each ``<!-- BEGIN <cmd> -->`` .. ``<!-- END <cmd> -->`` block of ``text``."""
    for cmd, body in blocks.items():
        pattern = re.compile(
            rf"(<!-- BEGIN {re.escape(cmd)} -->\n).*?(<!-- END {re.escape(cmd)} -->)", re.S
        )
        if not pattern.search(text):
            raise ConfigError(f"no '<!-- BEGIN {cmd} -->' ... '<!-- END {cmd} -->' block")
        text = pattern.sub(functools.partial(_splice, body=body), text)
    return text


def _run_doc(args: argparse.Namespace) -> int:
    if args.update:
        path = Path(args.update)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise ConfigError(f"{path}: {err.strerror or err}") from err
        try:
            new = update_markdown(text, _blocks())
        except ConfigError as err:
            raise ConfigError(f"{path}: {err}") from err
        path.write_text(new, encoding="utf-8")
        print(f"updated {path}")
        return 0
    print(frame_tables_markdown(_databases()), end="")
    return 0
