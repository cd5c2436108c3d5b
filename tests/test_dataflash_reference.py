"""The DataFlash reader's numpy parsing reads every field the project uses as pymavlink's DFReader does:
on every shared ArduPilot log, on the synthetic logs of every layout the tests write, and on the
damaged and edited logs the tests build (cut short, bytes inserted, time stamps damaged, a format
redefined, flipped bytes). Where DFReader stops (its indexer gives up at a header of an undefined
type), the reader resynchronises: it reads what DFReader reads and what follows."""

from __future__ import annotations

import struct

import numpy as np
import pytest

import synthetic_logs as syn
from dataflash_edit import DataFlashLog
from dataflash_reference import assert_same_rows, dfreader_collect
from quadfdd.logs.dataflash import _collect
from shared_data import DATA

pytest.importorskip("pymavlink")

SHARED = sorted((DATA / "ardupilot_cutprop").glob("*.BIN")) if (DATA / "ardupilot_cutprop").is_dir() else []


def compare(path, until=None):
    """The reader's rows, counts and first time stamp against DFReader's on `path` (on its part before a
    redefined format, which the reader reads alone)."""
    rows, counts, t0, cuts, _ = _collect(path)
    if cuts:  # DFReader reads the part before the redefinition, as a file of its own
        head = path.with_name("head_" + path.name)
        head.write_bytes(path.read_bytes()[:path.stat().st_size - cuts[0][0]])
        path = head
    want_rows, want_counts, want_t0, stopped = dfreader_collect(path)
    if until is None and stopped < path.stat().st_size - 3:
        until = stopped  # DFReader gave up there: the reader must agree up to it
    assert_same_rows(rows, want_rows, until)
    assert t0 == want_t0
    if until is None:
        assert counts == want_counts
    return rows


@pytest.mark.skipif(not SHARED, reason="../shared/data is absent")
@pytest.mark.parametrize("path", SHARED, ids=lambda p: p.name)
def test_every_shared_log_reads_as_dfreader_reads_it(path):
    rows = compare(path)
    assert len(rows["ATT"]) > 500 and len(rows["PARM"]) > 100


@pytest.mark.parametrize("kwargs", [{}, {"attitude": "NKF1"}, {"attitude": "XKF1"}, {"attitude": "AHR2"},
                                    {"battery": "CURR"}, {"rcou": False, "armed": False},
                                    {"nan_attitude": [(3.0, 5.0)]}], ids=str)
def test_synthetic_logs_of_every_layout(tmp_path, kwargs):
    compare(syn.write_dataflash(tmp_path / "s.BIN", **kwargs))


def _damaged(tmp_path, damage):
    raw = syn.write_dataflash(tmp_path / "full.BIN").read_bytes()
    path = tmp_path / "damaged.BIN"
    path.write_bytes(damage(raw))
    return path


@pytest.mark.parametrize("damage", {
    "cut mid-message": lambda raw: raw[:len(raw) // 2 + 7],
    "cut inside a header": lambda raw: raw[:raw.index(b"\xa3\x95", len(raw) // 2) + 2],
    "bytes inserted": lambda raw: raw[:len(raw) // 3] + b"\x00\xa3\x17garbage" + raw[len(raw) // 3:],
    "a block of zeros": lambda raw: raw[:len(raw) // 2] + bytes(300) + raw[len(raw) // 2:],
    "a huge time stamp": lambda raw: raw.replace(struct.pack("<Q", 45_000_000), struct.pack("<Q", 10**14)),
    "trailing garbage": lambda raw: raw + np.random.default_rng(3).bytes(700),
}.items(), ids=lambda d: d[0] if isinstance(d, tuple) else None)
def test_damaged_logs(tmp_path, damage):
    compare(_damaged(tmp_path, damage[1]))


def test_a_redefined_format_is_read_up_to_the_redefinition(tmp_path):
    raw = syn.write_dataflash(tmp_path / "full.BIN").read_bytes()
    fmt = b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", raw[raw.index(b"ATT\0") - 2], 3 + 8 + 7 * 4, b"ATT",
                                         b"Qfffffff", b"TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,Extra")
    path = tmp_path / "redefined.BIN"
    at = raw.index(b"\xa3\x95", len(raw) // 2)
    path.write_bytes(raw[:at] + fmt + raw[at:])
    rows = compare(path)
    assert rows["ATT"][-1, -1] <= at


@pytest.mark.parametrize("seed", range(12))
def test_flipped_bytes(tmp_path, seed):
    """Random bytes overwritten: where DFReader reads the log (it refuses one with a damaged FMT), the
    reader reads the same up to where DFReader stops, or all of it."""
    rng = np.random.default_rng(seed)
    raw = bytearray(syn.write_dataflash(tmp_path / "full.BIN").read_bytes())
    for at in rng.integers(0, len(raw), size=8):
        raw[at] = int(rng.integers(0, 256))
    path = tmp_path / "flipped.BIN"
    path.write_bytes(bytes(raw))
    try:
        dfreader_collect(path)
    except Exception:  # DFReader raises on a format it cannot parse; the reader's own outcome is tested elsewhere
        pytest.skip("DFReader refuses this damage")
    compare(path)


def test_an_undefined_type_byte_is_skipped_not_the_rest_of_the_log(tmp_path):
    """A header whose type byte no FMT defines: DFReader's indexer stops there; the reader skips it and
    reads the rest as the undamaged log has it."""
    raw = syn.write_dataflash(tmp_path / "full.BIN").read_bytes()
    at = raw.index(b"\xa3\x95", len(raw) // 2)
    damaged = raw[:at] + b"\xa3\x95\xfe" + raw[at:]
    path = tmp_path / "undefined.BIN"
    path.write_bytes(damaged)
    rows = compare(path)  # as DFReader up to the damage
    intact, *_ = _collect(tmp_path / "full.BIN")
    for kind in ("ATT", "RATE", "RCOU", "BAT"):  # and then as the intact log (its offsets 3 bytes later)
        shifted = rows[kind].copy()
        shifted[shifted[:, -1] > at, -1] -= 3
        np.testing.assert_array_equal(shifted, intact[kind])
    assert _collect(path)[4] == (3, 1)  # the 3 bytes skipped, in one place


@pytest.mark.skipif(not SHARED, reason="../shared/data is absent")
@pytest.mark.parametrize("layout", ["3.4", "3.5", "4.4"])
def test_edited_shared_logs_of_older_layouts(tmp_path, layout):
    """The shared log rewritten into older releases' layouts (`test_log_layouts`): BAT/CURR, IMU without
    an instance, RCOU signed."""
    log = DataFlashLog(SHARED[0].read_bytes())
    battery = {"3.4": ("CURR", "Qfff", "TimeUS,Volt,Curr,CurrTot"),
               "3.5": ("BAT", "Qffffcf", "TimeUS,Volt,VoltR,Curr,CurrTot,Temp,Res"),
               "4.4": ("BAT", "QBfffffcfBBB", "TimeUS,Inst,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res,RemPct,H,SH")}
    name, fmt, columns = battery[layout]
    log.redefine("BAT", fmt, columns, rename=name)
    if layout == "3.4":
        log.redefine("RCOU", "Q" + "h" * 14, "TimeUS," + ",".join(f"C{i}" for i in range(1, 15)))
    if layout != "4.4":  # rates from IMU then; 3.6's IMU columns are longer than the 64 bytes FMT holds
        log.redefine("RATE", "Qffffff", "TimeUS,RDes,R,PDes,P,YDes,Y", rename="RATX")
        log.redefine("IMU", *{"3.4": ("QffffffIIfBB", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,ErrG,ErrA,Temp,GyHlt,"
                                               "AcHlt"),
                              "3.5": ("QffffffIIfBBHH", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,ErrG,ErrA,Temp,"
                                               "GyHlt,AcHlt,GHz,AHz")}[layout])
    path = tmp_path / f"layout_{layout}.BIN"
    path.write_bytes(log.to_bytes())
    rows = compare(path)
    assert ("IMU" in rows) == (layout != "4.4")


def test_messages_gathered_in_small_chunks_read_the_same(tmp_path, monkeypatch):
    import quadfdd.logs.dataflash_frames as frames

    path = syn.write_dataflash(tmp_path / "s.BIN")
    whole = _collect(path)[0]
    monkeypatch.setattr(frames, "GATHER_ROWS", 7)
    chunked = _collect(path)[0]
    for kind in ("ATT", "RATE", "RCOU", "BAT", "EV"):
        np.testing.assert_array_equal(chunked[kind], whole[kind])
    assert chunked["PARM"] == whole["PARM"]
