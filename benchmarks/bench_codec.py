"""Pack and parse per frame: our `Packer` + `Parser` vs plain cantools encode/decode.

Usage::

    .venv/bin/python benchmarks/bench_codec.py [--rounds N] [--repeat R] [--functions]

The frames of one 500 Hz cycle (``VALVE_CMD_1..4`` on the valves bus, ``POS_1..4`` and
``PRES_1..4`` on the sensors bus) with values that change every round. Ours: ``Packer.pack``
(range check, alive counter, E2E CRC, `can.Message`) then ``Parser.update`` (DLC, CRC,
counter, range check, decode) and ``Parser.values``. Baseline, same payloads: cantools'
``Message.encode`` (strict range check, given our CRC and counter values) and
``Database.decode_message(..., decode_choices=False)``: no E2E work and no frame object, so
the ratio is conservative. The benchmark also checks that every payload is bit-identical to
cantools' and counts decoded values that differ (ours divides by ``1/scale`` when that is an
integer, so it may differ from cantools' ``raw * scale`` in the last bit, by design).
Best of R interleaved runs of N rounds each.

``--functions`` adds, per message, the codec's functions alone (timeit, best of 5): the
codec kernel's `Encoder.encode`, `Decoder.decode`, `Crc.crc` (`hil.can.codec_kernel`, in
the form that runs: compiled or pure) against the straight-line functions of
`hil.can.codegen`, on the same values and payload.
"""

from __future__ import annotations

import argparse
import time
import timeit
from collections.abc import Callable
from functools import partial
from typing import Any

from _common import machine

from hil.can import codec_kernel, codegen
from hil.can.database import load_bus
from hil.can.layout import message_layout
from hil.can.packer import Packer
from hil.can.parser import Parser

N_LEGS = 4


def _values(k: int) -> list[tuple[str, str, dict[str, float]]]:
    s = (k % 200 - 100) * 0.5
    out: list[tuple[str, str, dict[str, float]]] = []
    for i in range(1, N_LEGS + 1):
        out.append(("valves", f"VALVE_CMD_{i}", {"SpoolSetpoint": s, "Enable": 1, "Mode": 1}))
    for i in range(1, N_LEGS + 1):
        out.append(
            ("sensors", f"POS_{i}", {"Position": s * 1e-3, "Velocity": s * 1e-3, "Status": 0})
        )
        pres = {"P1": 5e6 + s * 1e4, "P2": 4e6 - s * 1e4, "Status": 0}
        out.append(("sensors", f"PRES_{i}", pres))
    return out


def _per_call_ns(fn: Callable[[], object], n: int = 20_000) -> float:
    return min(timeit.repeat(fn, number=n, repeat=5)) / n * 1e9


def functions(dbs: dict[str, Any]) -> None:
    """Print the kernel's and codegen's encode, decode and CRC per call, one message each."""
    form = "compiled" if not codec_kernel.__file__.endswith(".py") else "pure Python"
    print(f"  codec functions per call (kernel {form} / codegen straight-line Python):")
    for bus, name in (("valves", "VALVE_CMD_1"), ("sensors", "POS_1"), ("sensors", "PRES_1")):
        lay = message_layout(dbs[bus], dbs[bus].get_message_by_name(name))
        values = {s.name: (s.minimum + s.maximum) / 2 for s in lay.signals}
        k_enc, g_enc = codegen.kernel_encoder(lay), codegen.compile_encoder(lay)
        data = g_enc(values, 3)
        k_values: dict[str, object] = dict(values)
        assert data is not None and k_enc.encode(k_values, 3) == data
        k_dec, g_dec = codegen.kernel_decoder(lay), codegen.compile_decoder(lay)
        assert lay.crc is not None
        k_crc, g_crc = codegen.kernel_crc(lay.crc), codegen.compile_crc(lay.crc)
        rows = (  # bound now (partial), not looked up when timed
            ("encode", partial(k_enc.encode, k_values, 3), partial(g_enc, values, 3)),
            ("decode", partial(k_dec.decode, data), partial(g_dec, data)),
            ("crc", partial(k_crc.crc, data), partial(g_crc, data)),
        )
        cells = [
            f"{what} {_per_call_ns(a):4.0f} / {_per_call_ns(b):4.0f} ns" for what, a, b in rows
        ]
        print(f"    {name:12s} " + ", ".join(cells))


def main() -> None:
    """Run both codecs over the same frames and print per-frame times and the ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--rounds", type=int, default=2000, help="cycles of 12 frames per run")
    ap.add_argument("--repeat", type=int, default=5, help="runs per codec (best is shown)")
    ap.add_argument(
        "--functions", action="store_true", help="also time the codec's functions alone"
    )
    args = ap.parse_args()
    dbs = {"valves": load_bus("valves"), "sensors": load_bus("sensors")}
    rounds = [_values(k) for k in range(args.rounds)]
    names = {b: [n for b2, n, _ in rounds[0] if b2 == b] for b in dbs}
    n_frames = args.rounds * len(rounds[0])
    period_ns = 2_000_000

    def ours() -> tuple[float, list[tuple[str, bytes | bytearray]]]:
        packers = {b: Packer(db) for b, db in dbs.items()}
        parsers = {b: Parser(db, names[b], loop_period_s=period_ns / 1e9) for b, db in dbs.items()}
        payloads: list[tuple[str, bytes | bytearray]] = []
        t0 = time.perf_counter()
        for k, frames in enumerate(rounds):
            t_ns = k * period_ns
            for bus, name, vals in frames:
                msg = packers[bus].pack(name, vals, t_ns)
                parser = parsers[bus]
                parser.update(msg, t_ns)
                parser.values(name)
                payloads.append((name, msg.data))
        return time.perf_counter() - t0, payloads

    def theirs(payloads: list[tuple[str, bytes | bytearray]]) -> tuple[float, int, int]:
        msgs = {n: dbs[b].get_message_by_name(n) for b in dbs for n in names[b]}
        # our CRC and counter values, so cantools encodes the very same payloads
        e2e = [{"CRC": p[0], "Counter": p[1] & 0x0F} for _, p in payloads]
        flat = [(bus, name, vals) for frames in rounds for bus, name, vals in frames]
        out: list[bytes] = []
        decoded: list[Any] = []
        t0 = time.perf_counter()
        for (bus, name, vals), extra in zip(flat, e2e, strict=True):
            m = msgs[name]
            data = m.encode({**vals, **extra}, scaling=True, strict=True)
            decoded.append(dbs[bus].decode_message(m.frame_id, data, decode_choices=False))
            out.append(data)
        dt = time.perf_counter() - t0
        mismatched = sum(bytes(a[1]) != b for a, b in zip(payloads, out, strict=True))
        return dt, mismatched, len(decoded)

    best_ours = best_theirs = float("inf")
    mismatched = 0
    for _ in range(args.repeat):  # interleaved: both see the same machine load
        dt, payloads = ours()
        best_ours = min(best_ours, dt)
        dt, mismatched, _n = theirs(payloads)
        best_theirs = min(best_theirs, dt)
    # decoded values: ours vs cantools on the same payloads
    value_diffs = 0
    parsers = {b: Parser(db, names[b], loop_period_s=period_ns / 1e9) for b, db in dbs.items()}
    packers = {b: Packer(db) for b, db in dbs.items()}
    for k, frames in enumerate(rounds[:200]):
        for bus, name, vals in frames:
            msg = packers[bus].pack(name, vals, k * period_ns)
            parsers[bus].update(msg, k * period_ns)
            st = parsers[bus].state(name)
            mine = st._values or {}
            ref = dbs[bus].decode_message(msg.arbitration_id, bytes(msg.data), decode_choices=False)
            assert isinstance(ref, dict)
            value_diffs += sum(mine[s] != ref[s] for s in mine)
    us_ours = best_ours / n_frames * 1e6
    us_theirs = best_theirs / n_frames * 1e6
    print(f"bench_codec: {n_frames} frames per run, best of {args.repeat}; {machine()}")
    print(f"  ours     pack+parse      {us_ours:6.2f} us/frame")
    print(f"  cantools encode+decode   {us_theirs:6.2f} us/frame")
    print(f"  ratio cantools/ours      {us_theirs / us_ours:6.2f}x")
    print(f"  payloads differing from cantools' encode: {mismatched} of {n_frames}")
    print(f"  decoded values differing from cantools' (first 200 rounds): {value_diffs}")
    if args.functions:
        functions(dbs)


if __name__ == "__main__":
    main()
