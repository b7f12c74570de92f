"""``hil dbc check | busload | doc`` (hil/cli/dbc_cmd.py) and the generated parts of docs/can.md."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from hil.cli import dbc_cmd
from hil.cli.main import main

from .conftest import FILES

DOCS = Path(__file__).resolve().parents[3] / "docs" / "can.md"


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_check_shipped_files_passes(capsys):
    code, out, _ = run(capsys, "dbc", "check")
    assert (code, out) == (0, "ok: 2 file(s), no rule violations\n")


@pytest.mark.parametrize(
    ("fixture", "expected"),
    [
        ("missing_cycle_time.dbc", "message STATUS (0x501): no GenMsgCycleTime"),
        ("duplicate_id.dbc", "message STATUS (0x500): duplicate frame ID, also used by CMD"),
        ("missing_crc.dbc", "message CMD (0x500): control-relevant frame has no CRC signal"),
        ("bad_syntax.dbc", "Invalid syntax at line 12, column 42"),
    ],
)
def test_check_broken_fixtures_fails_with_one_line_each(capsys, fixture, expected):
    code, out, err = run(capsys, "dbc", "check", str(FILES / fixture))
    assert code == 1 and err == ""
    lines = out.splitlines()
    assert any(expected in line for line in lines), out
    assert all(line.startswith(str(FILES / fixture) + ": ") for line in lines)


def test_check_cross_file_duplicate(capsys):
    import dbc

    code, out, _ = run(
        capsys, "dbc", "check", str(dbc.path("rig_valves.dbc")), str(FILES / "dup_valves_id.dbc")
    )
    assert code == 1
    assert "EXTRA_CMD (0x101): frame ID also used on bus valves by VALVE_CMD_1" in out


def test_busload_default_within_limit(capsys):
    code, out, _ = run(capsys, "dbc", "busload", "--json")
    assert code == 0
    loads = json.loads(out)
    assert [x["bus"] for x in loads] == ["valves", "sensors"]
    assert all(0 < x["load"] <= 0.5 for x in loads)
    assert all(x["rate_hz"] == 500.0 and not x["fd"] for x in loads)


def test_busload_table_and_limit(capsys):
    code, out, _ = run(capsys, "dbc", "busload")
    assert code == 0 and "bus valves: classic CAN 1 Mbit/s, loop 500 Hz" in out
    assert "VALVE_CMD_1      0x101   4         2      500    95" in out
    code, out, _ = run(capsys, "dbc", "busload", "--rate", "1000")
    assert code == 1 and "bus sensors: load 96.75% exceeds the limit 50 %" in out
    code, out, _ = run(capsys, "dbc", "busload", "--rate", "1000", "--fd", "--markdown")
    assert code == 0 and "CAN FD 1/5 Mbit/s, loop 1000 Hz" in out
    code, out, _ = run(capsys, "dbc", "busload", "--one-channel")
    assert code == 1 and "bus valves+sensors" in out


def test_busload_bad_rate(capsys):
    code, _, err = run(capsys, "dbc", "busload", "--rate", "0")
    assert code == 1 and err == "error: --rate: must be a finite rate > 0 Hz, got 0\n"


def test_doc_prints_frame_tables(capsys):
    code, out, _ = run(capsys, "dbc", "doc")
    assert code == 0
    assert "### Bus `valves`" in out and "### Bus `sensors`" in out
    assert "| VALVE_CMD_1 | 0x101 | 4 | 2 ms (loop) | CTRL | VALVE_1 | 0x11 |" in out
    assert "| POS_1..4 | Position | 16+24 | int24 | 1e-06 | m | -8 .. 8 |  |" in out


def test_docs_can_md_generated_blocks_are_current():
    text = DOCS.read_text(encoding="utf-8")
    assert dbc_cmd.update_markdown(text, dbc_cmd._blocks()) == text, (
        "docs/can.md is stale: run `hil dbc doc --update docs/can.md`"
    )


def test_doc_update_rewrites_blocks(tmp_path, capsys):
    md = tmp_path / "x.md"
    blocks = [
        f"<!-- BEGIN {cmd} -->\nold\n<!-- END {cmd} -->"
        for cmd in ("hil dbc doc", "hil dbc busload --markdown", "hil dbc busload --scenarios")
    ]
    md.write_text("intro\n" + "\n".join(blocks) + "\nend\n")
    code, out, _ = run(capsys, "dbc", "doc", "--update", str(md))
    assert code == 0 and out == f"updated {md}\n"
    text = md.read_text()
    assert "old" not in text and "### Bus `valves`" in text and text.endswith("end\n")
    md.write_text("no blocks")
    code, _, err = run(capsys, "dbc", "doc", "--update", str(md))
    assert code == 1 and "no '<!-- BEGIN hil dbc doc -->'" in err and err.count("\n") == 1


def test_busload_help_and_bad_numbers(capsys):
    with pytest.raises(SystemExit) as done:  # was a ValueError traceback (a bare % in it)
        run(capsys, "dbc", "busload", "--help")
    assert done.value.code == 0 and "(default 50 %)" in capsys.readouterr().out
    for args, says in ((["--rate", "inf"], "--rate"), (["--limit", "nan"], "--limit")):
        code, out, err = run(capsys, "dbc", "busload", *args)
        assert code == 1 and out == "" and err.startswith(f"error: {says}: ")


# -- hil dbc check --nodes -------------------------------------------------------------------


def test_check_nodes_shipped_files_pass(capsys):
    code, out, _ = run(capsys, "dbc", "check", "--nodes")
    assert (code, out) == (
        0,
        "ok: 2 file(s), no rule violations, nothing the nodes need is missing\n",
    )


def _without_message(text: str, frame_id: int) -> str:
    """The DBC text without message ``frame_id``: its BO_ block and every line about it."""
    lines = text.splitlines(keepends=True)
    out, skipping = [], False
    for line in lines:
        if line.startswith(f"BO_ {frame_id} "):
            skipping = True
            continue
        if skipping and line.startswith(" SG_ "):
            continue
        skipping = False
        if re.match(rf"(CM_ (BO_|SG_)|VAL_|BA_ \"\w+\" BO_) {frame_id} ", line):
            continue
        out.append(line)
    return "".join(out)


def _copy(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_check_nodes_reports_each_missing_piece_on_its_line(tmp_path, capsys):
    import dbc

    valves = dbc.path("rig_valves.dbc").read_text(encoding="utf-8")
    sensors = dbc.path("rig_sensors.dbc").read_text(encoding="utf-8")
    no_reset = _copy(tmp_path, "no_reset.dbc", _without_message(valves, 17))
    renamed = _copy(
        tmp_path,
        "renamed.dbc",
        sensors.replace(
            ' SG_ P2 : 32|16@1+ (1000,-100000) [-100000|50000000] "Pa" CTRL\n\nBO_ 531',
            ' SG_ P_2 : 32|16@1+ (1000,-100000) [-100000|50000000] "Pa" CTRL\n\nBO_ 531',
        ).replace("CM_ SG_ 530 P2 ", "CM_ SG_ 530 P_2 "),
    )
    table = 'VAL_ 387 State 0 "INIT" 1 "DISABLED" 2 "ENABLED" 3 "FAULT" 4 "SAFE" ;'
    no_safe = _copy(tmp_path, "no_safe.dbc", valves.replace(table, table.replace(' 4 "SAFE"', "")))
    for path, line in (
        (no_reset, f"{no_reset}: bus valves: no message CTRL_RESET (the controller reads it)"),
        (renamed, f"{renamed}: message PRES_2 (0x212): no signal P2 (the controller reads it)"),
        (
            no_safe,
            f"{no_safe}: message VALVE_STATUS_3 (0x183): signal State: value table lacks 4 SAFE",
        ),
    ):
        assert run(capsys, "dbc", "check", str(path))[:2] == (
            0,
            "ok: 1 file(s), no rule violations\n",
        )
        code, out, err = run(capsys, "dbc", "check", "--nodes", str(path))
        assert (code, out, err) == (1, line + "\n", "")


def test_check_nodes_on_both_buses_at_once(tmp_path, capsys):
    """Findings of each bus, from the files that make it up; a bus not given is not checked."""
    import dbc

    valves = dbc.path("rig_valves.dbc").read_text(encoding="utf-8")
    no_hb = _copy(tmp_path, "no_hb.dbc", _without_message(valves, 128))
    code, out, _ = run(
        capsys, "dbc", "check", "--nodes", str(no_hb), str(dbc.path("rig_sensors.dbc"))
    )
    assert (code, out) == (
        1,
        f"{no_hb}: bus valves: no message CTRL_HEARTBEAT (the controller sends it)\n",
    )
    code, out, _ = run(capsys, "dbc", "check", "--nodes", str(FILES / "minimal.dbc"))
    assert code == 1
    assert out.endswith(
        "bus 'test' is none of the rig's buses (valves, sensors): the nodes do not use it\n"
    )
