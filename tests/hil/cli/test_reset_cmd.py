"""``hil reset``: the frames it sends pass the controller's parser as a reset request."""

from __future__ import annotations

import uuid
from pathlib import Path

import pytest

from hil.can.bus import BusConfig, open_bus
from hil.can.database import load_bus
from hil.can.parser import FrameResult, Parser
from hil.cli.main import main
from hil.runtime.loop import close_all


def config(tmp_path: Path) -> tuple[Path, str]:
    channel = f"reset-{uuid.uuid4().hex[:8]}"
    p = tmp_path / "node.toml"
    p.write_text(f'[buses.valves]\ninterface = "virtual"\nchannel = "{channel}"\n')
    return p, channel


def received(channel: str, argv: list[str]) -> tuple[int, Parser, list[FrameResult]]:
    db = load_bus("valves")
    reset_id = db.get_message_by_name("CTRL_RESET").frame_id
    parser = Parser(db, ["CTRL_RESET"])  # as the controller node tracks it
    rx = open_bus(BusConfig("virtual", channel), [reset_id])
    try:
        code = main(argv)
        results = []
        while (msg := rx.recv(0.1)) is not None:
            results.append(parser.update(msg, round(msg.timestamp * 1e9)))
    finally:
        close_all([rx])
    return code, parser, results


def test_reset_request_reaches_the_controller_parser(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p, channel = config(tmp_path)
    code, parser, results = received(channel, ["reset", "--config", str(p), "--interval", "0.01"])
    assert code == 0
    assert results == [FrameResult.OK] * 5
    values = parser.values("CTRL_RESET")
    assert values is not None and values["ResetRequest"] == 0  # released again
    out = capsys.readouterr().out
    assert out.strip() == (
        f"pressed reset: sent 5 CTRL_RESET frames (ResetRequest 0 0 0 1 0) on virtual:{channel}"
    )


def test_the_press_resets_a_controller_that_never_heard_the_panel() -> None:
    """No panel on the bus before: the press alone is a 0 -> 1 edge for the controller
    (three 1s, as `hil reset` sent before, are not: they could be a stuck button)."""
    from controller.states import Fault, Mode
    from hil.cli.reset_cmd import press_sequence
    from tests.controller.test_node import _pair_with_panel

    for sequence, resets in ((press_sequence(), True), ([1, 1, 1], False)):
        # E-stop 0.3-0.4 s; the press starts at 0.6 s, one frame per 100 ms (k: 2 ms cycles)
        def panel(k: int, seq: list[int] = sequence) -> int | None:
            i, r = divmod(k - 300, 50)
            return seq[i] if k >= 300 and r == 0 and i < len(seq) else None

        ctl, tr = _pair_with_panel("estop@0.3-0.4", 700, panel)
        want = (Mode.RUNNING, Fault.NONE) if resets else (Mode.FAULT, Fault.ESTOP)
        assert (ctl.mode, ctl.fault) == want, (sequence, tr)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--count", "0"], "--count: must be 1..10"),
        (["--count", "11"], "--count: must be 1..10"),
        (["--count", "1000000000"], "--count: must be 1..10"),
        (["--interval", "1"], "--interval: must be in"),
    ],
)
def test_bad_options_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    p, _ = config(tmp_path)
    assert main(["reset", "--config", str(p), *args]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {message}")
