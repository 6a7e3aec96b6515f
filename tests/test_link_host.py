"""The serial link's firmware side (frame parser, commands, EEPROM slots, table
validator), compiled for the host from the firmware's own sources, driven by
the real hopbot.link client: clean uploads, >= 1000 corrupted uploads, noisy
links, refused tables and >= 1000 power cuts during EEPROM saves.
"""

from __future__ import annotations

import binascii
import re
import struct
import subprocess
from dataclasses import replace

import link_host as lh
import numpy as np
import pytest

from hopbot import link
from hopbot.table import layout as L
from hopbot.table.codec import decode, encode

CORRUPT_SESSIONS = 1200
POWER_CUTS = 1000


@pytest.fixture(scope="module")
def libpath(tmp_path_factory):
    return lh.build(tmp_path_factory.mktemp("hostlib"))


@pytest.fixture()
def board(libpath):
    b = lh.Board(libpath)
    b.erase()
    assert b.power_on() == 0
    return b


@pytest.fixture(scope="module")
def tables():
    """Four distinct valid tables: the built-in one and variants of it."""
    base = lh.default_table_bytes()
    t = decode(base)
    out = [base]
    for idle, hops in ((25, 3), (60, 0), (10, 7)):
        out.append(encode(replace(t, idle_frames=idle, hops=hops)))
    assert len({bytes(x) for x in out}) == 4
    return out


def client(board, **kw) -> link.Client:
    tr = lh.BoardTransport(board, **kw)
    return link.Client(tr, clock=tr.clock, seq=0)


def upload_stream(data: bytes, seq0: int, chunk: int = link.MAX_CHUNK,
                  commit_crc: int | None = None) -> list[bytes]:
    """The frames of one upload session, written independently of hopbot.link."""
    crc = binascii.crc_hqx(data[:-2], 0)
    frames = []

    def frame(cmd, payload):
        head = bytes([0x7E, len(payload), (seq0 + len(frames)) & 0xFF, cmd]) + payload
        frames.append(head + struct.pack("<H", binascii.crc_hqx(head, 0)))

    frame(0x10, struct.pack("<HH", len(data), crc))
    for off in range(0, len(data), chunk):
        frame(0x11, struct.pack("<H", off) + data[off:off + chunk])
    frame(0x12, struct.pack("<H", crc if commit_crc is None else commit_crc))
    return frames


def test_host_crc_is_xmodem(libpath):
    """The host build's CRC (avr-libc's documented C equivalent) is crc_hqx."""
    b = lh.Board(libpath)
    rng = np.random.default_rng(1)
    for _ in range(20):
        data = rng.integers(0, 256, int(rng.integers(0, 300))).astype(np.uint8).tobytes()
        c = 0
        for byte in data:
            c = b.lib._crc_xmodem_update(c, byte)
        assert c == binascii.crc_hqx(data, 0)
    c = 0
    for byte in b"123456789":
        c = b.lib._crc_xmodem_update(c, byte)
    assert c == 0x31C3


def _c_values(tmp_path, header: str, names: list[str]) -> dict[str, int]:
    """The values of C expressions, compiled against a firmware header."""
    prog = ["#include <stdio.h>", f'#include "{lh.FIRMWARE}/{header}"', "int main(void){"]
    prog += [f'printf("{n} %ld\\n", (long)({n}));' for n in names] + ["return 0;}"]
    (tmp_path / "p.c").write_text("\n".join(prog))
    subprocess.run(["cc", "-o", str(tmp_path / "p"), str(tmp_path / "p.c")], check=True)
    out = subprocess.run([str(tmp_path / "p")], capture_output=True, text=True, check=True)
    return {k: int(v) for k, v in (line.split() for line in out.stdout.splitlines())}


def test_generated_protocol_files_are_current():
    from hopbot.link import protogen

    assert protogen.main(["--check", "--root", str(lh.REPO)]) == 0


def test_protocol_numbers_agree_with_c_header(tmp_path):
    """Every number and reply offset of firmware/link_proto.h, compiled, equals
    hopbot.link's (both generated from shared/link_protocol/protocol.toml)."""
    text = (lh.FIRMWARE / "link_proto.h").read_text()
    names = re.findall(r"#define (LINK_\w+) ", text) + re.findall(r"^    (TABLE_\w+) =", text,
                                                                  re.M)
    got = _c_values(tmp_path, "link_proto.h", names)
    offsets = {f"LINK_{reply.upper()}_{name.upper()}": off for reply, fields in
               (("identify", link.IDENTIFY_FIELDS), ("status", link.STATUS_FIELDS))
               for name, _, off in fields}
    for name, value in got.items():
        if name in offsets:
            assert offsets[name] == value, name
            continue
        py = {"LINK_OK": "OK"}.get(name, name[len("LINK_"):] if name.startswith("LINK_")
                                   else name)
        assert getattr(link, py) == value, name
    assert got["LINK_STATUS_SIZE"] == link.STATUS_SIZE and \
        got["LINK_IDENTIFY_SIZE"] == link.IDENTIFY_SIZE
    assert len(got) >= 70
    # The refusal reasons are the validator's own results (enum table_status).
    assert got["TABLE_BAD_PULSE"] == board_refusal_of_servo_range(tmp_path)


def board_refusal_of_servo_range(tmp_path) -> int:
    """The code the host build of the validator returns for a clamp below 500 us."""
    b = lh.Board(lh.build(tmp_path / "v"))
    data = bytearray(lh.default_table_bytes())
    o = L.SIZES["header"] + dict((n, o) for n, _, _, o in L.RECORDS["joint"])["min_tick"]
    struct.pack_into("<H", data, o, 900)
    return b.lib.hl_validate(_resign(data), len(data), 1)


def test_protocol_hash_follows_the_protocol_not_its_comments():
    from hopbot.link import protogen

    text = (lh.REPO / protogen.SOURCE).read_text()
    base = protogen.proto_hash(protogen.parse(text))
    assert base == link.PROTO_HASH
    assert protogen.proto_hash(protogen.parse("# note\n" + text.replace(" = ", "="))) == base
    retexted = text.replace('text = "bad magic"', 'text = "not a table"')
    assert protogen.proto_hash(protogen.parse(retexted)) == base
    moved = text.replace('name = "save_left"', 'name = "save_left2"')
    assert protogen.proto_hash(protogen.parse(moved)) != base
    renumbered = text.replace("code = 0x13", "code = 0x14")
    assert protogen.proto_hash(protogen.parse(renumbered)) != base


def test_c_header_format_hash_is_the_python_one(tmp_path):
    prog = ["#include <stdio.h>", f'#include "{lh.FIRMWARE}/table_layout.h"',
            'int main(void){printf("%lu", (unsigned long)HBT_FORMAT_HASH); return 0;}']
    (tmp_path / "h.c").write_text("\n".join(prog))
    subprocess.run(["cc", "-o", str(tmp_path / "h"), str(tmp_path / "h.c")], check=True)
    out = subprocess.run([str(tmp_path / "h")], capture_output=True, text=True, check=True)
    assert int(out.stdout) == L.FORMAT_HASH


def test_identify_and_clean_uploads(board, tables):
    c = client(board)
    ident = c.handshake()
    assert (ident.proto_version, ident.format_version, ident.format_hash, ident.proto_hash) \
        == (2, L.VERSION, L.FORMAT_HASH, link.PROTO_HASH)
    assert ident.capacity == 2048 - 8 == link.UPLOAD_CAPACITY
    act, src = board.active()
    assert act == tables[0] and src == link.SRC_FLASH
    seen = []
    for n, data in enumerate(tables[1:] + tables[:2]):
        done = []
        c.upload(data, ident.capacity, progress=lambda a, b: done.append((a, b)))
        assert done[-1] == (len(data), len(data))
        act, src = board.active()
        assert act == data
        seen.append(src)
        st = c.status()
        assert (st.table_len, st.table_crc, st.table_id) == \
            (len(data), struct.unpack_from("<H", data, len(data) - 2)[0], n + 1)
        assert st.state == link.STATE_STOPPED
        assert c.read_table(st.table_len) == data
        # A power cycle boots the newest slot.
        board.power_on()
        assert board.active()[0] == data
    assert seen == [1, 2, 1, 2, 1]       # stages alternate between the two slots
    assert c.retransmissions == 0


def test_start_stop_and_errors(board, tables):
    c = client(board)
    c.stop()
    assert c.status().state == link.STATE_STOPPED
    c.start(3)
    assert c.status().state == L.STATE_IDLE
    with pytest.raises(link.DeviceError) as exc:
        c.start()
    assert exc.value.status == link.E_BUSY
    with pytest.raises(link.DeviceError) as exc:
        c._ok(link.CMD_COMMIT, b"\0\0")
    assert exc.value.status == link.E_NO_UPLOAD
    with pytest.raises(link.DeviceError) as exc:
        c._ok(0x55)
    assert exc.value.status == link.E_UNKNOWN
    with pytest.raises(link.DeviceError) as exc:
        c._ok(link.CMD_BEGIN, struct.pack("<HH", 2041, 0))
    assert exc.value.status == link.E_TOO_BIG
    with pytest.raises(link.DeviceError) as exc:
        c._ok(link.CMD_READ, struct.pack("<HB", len(tables[0]) - 3, 4))
    assert exc.value.status == link.E_RANGE


def test_naks_name_the_dropped_frame(board):
    """A frame dropped for its CRC draws a NAK with that frame's SEQ and reason 1; a
    LEN above 248 (the frame's SEQ has not come yet) a NAK with SEQ 0 and reason 2,
    not the SEQ of the frame before it."""
    good = link.encode_frame(41, link.CMD_STATUS)
    board.feed(good)
    bad = bytearray(link.encode_frame(77, link.CMD_STATUS))
    bad[-1] ^= 0x55
    board.feed(bytes(bad) + bytes([0x7E, 249]))
    frames = link.FrameParser().feed(board.take())
    assert [f.seq for f in frames if f.cmd == link.CMD_NAK] == [77, 0]
    assert [f.payload for f in frames if f.cmd == link.CMD_NAK] == [b"\x01", b"\x02"]
    assert frames[0].seq == 41 and frames[0].cmd == link.CMD_STATUS | link.REPLY


def test_link_counters_saturate(board):
    """70 000 stray bytes and 70 000 length errors: the 16-bit counters stop at
    65535 instead of wrapping to a small number."""
    for _ in range(7):
        board.feed(b"\x00" * 10_000)
        board.feed(bytes([0x7E, 0xFF]) * 10_000)
        board.take()
    st = client(board).status()
    assert (st.skipped, st.len_errors) == (65535, 65535)
    assert st.frames == 1 and st.crc_errors == 0


def _resign(data: bytearray) -> bytes:
    struct.pack_into("<H", data, len(data) - 2, binascii.crc_hqx(bytes(data[:-2]), 0))
    return bytes(data)


@pytest.mark.parametrize("field,value,reason", [
    ("magic", 0, 1), ("version", L.VERSION - 1, 2), ("version", L.VERSION + 1, 2),
    ("timer_hz", 1_000_000, 5), ("n_phases", 0, 6), ("joint0.max_tick", 39999, 7),
    ("joint1.min_tick", 900, 10), ("phase0.kind", 9, 8), ("phase0.seg_count", 0, 9),
    ("phase0.stop_frames", 0xFFFF, 8),
])
def test_invalid_table_refused_with_reason(board, tables, field, value, reason):
    """A table with a good CRC that breaks a rule is refused with its reason code
    and the active table stays; then a clean upload goes through."""
    data = bytearray(tables[1])
    offs = {n: (o, t) for n, t, _, o in L.RECORDS["header"]}
    if field.startswith("joint"):
        j, name = int(field[5]), field.split(".")[1]
        o, t = {n: (o, t) for n, t, _, o in L.RECORDS["joint"]}[name]
        o += L.SIZES["header"] + j * L.SIZES["joint"]
    elif field.startswith("phase"):
        name = field.split(".")[1]
        o, t = {n: (o, t) for n, t, _, o in L.RECORDS["phase"]}[name]
        o += L.SIZES["header"] + L.JOINTS * L.SIZES["joint"]
    else:
        o, t = offs[field]
    struct.pack_into({"u8": "<B", "u16": "<H", "u32": "<I"}[t], data, o, value)
    bad = _resign(data)
    c = client(board)
    with pytest.raises(link.Refused) as exc:
        c.upload(bad)
    assert exc.value.reason == reason
    assert board.active() == (tables[0], link.SRC_FLASH)
    assert c.status().last_refusal == reason
    board.power_on()
    assert board.active() == (tables[0], link.SRC_FLASH)
    c = client(board)
    c.upload(tables[2])
    assert board.active()[0] == tables[2]


def test_commit_crc_mismatch_refused(board, tables):
    frames = upload_stream(tables[1], 0, commit_crc=0x1234)
    for f in frames:
        board.feed(f)
    replies = link.FrameParser().feed(board.take())
    assert replies[-1].payload[0] == link.E_CRC
    assert board.active()[0] == tables[0]


def _mutate(frames: list[bytes], rng: np.random.Generator) -> tuple[bytes, list[str]]:
    """One damaged session: 1..4 of bit flips, truncation, dropped, duplicated or
    inserted bytes and garbage between frames."""
    parts = [bytearray(f) for f in frames]
    kinds = []
    for _ in range(int(rng.integers(1, 5))):
        kind = str(rng.choice(["flip", "truncate", "drop", "dup", "insert", "garbage"]))
        kinds.append(kind)
        i = int(rng.integers(len(parts)))
        p = parts[i]
        if kind == "garbage":
            junk = rng.integers(0, 256, int(rng.integers(1, 300))).astype(np.uint8)
            if rng.random() < 0.3:
                junk[rng.integers(len(junk))] = 0x7E
            parts.insert(i, bytearray(junk.tobytes()))
            continue
        if not p:
            continue
        at = int(rng.integers(len(p)))
        if kind == "flip":
            p[at] ^= 1 << int(rng.integers(8))
        elif kind == "truncate":
            del p[at:]
            if rng.random() < 0.5:          # the session ends there
                del parts[i + 1:]
        elif kind == "drop":
            del p[at:at + int(rng.integers(1, 8))]
        elif kind == "dup":
            n = int(rng.integers(1, 8))
            p[at:at] = p[at:at + n]
        else:
            p[at:at] = rng.integers(0, 256, int(rng.integers(1, 8))).astype(np.uint8).tobytes()
    return b"".join(bytes(p) for p in parts), kinds


def test_corrupted_uploads_never_activate_a_bad_table(board, tables):
    """>= 1000 damaged upload sessions: the active table is always exactly the
    old or the new one (never anything else), survives a power cycle, and the
    next clean upload through the client succeeds."""
    rng = np.random.default_rng(2024)
    kept = activated = 0
    cur = 0
    for n in range(CORRUPT_SESSIONS):
        new = (cur + 1 + int(rng.integers(3))) % 4
        stream, kinds = _mutate(upload_stream(tables[new], int(rng.integers(256)),
                                              chunk=int(rng.choice([64, 128, 240]))), rng)
        board.feed(stream)
        board.take()
        act, _ = board.active()
        assert act in (tables[cur], tables[new]), (n, kinds)
        if act == tables[cur]:
            kept += 1
        else:
            activated += 1
        if n % 10 == 0:
            board.power_on()
            assert board.active()[0] == act, (n, kinds)
        cur = tables.index(act)
        nxt = (cur + 1) % 4
        client(board).upload(tables[nxt])
        assert board.active()[0] == tables[nxt], n
        cur = nxt
    assert kept > CORRUPT_SESSIONS // 2 and activated > 10, (kept, activated)
    print(f"corrupted sessions {CORRUPT_SESSIONS}: old kept {kept}, new (undamaged "
          f"content) activated {activated}")


def test_noisy_link_uploads_recover(board, tables):
    """Both directions damaged at random: the client's retransmissions get the
    table through, or it gives up with the old table still active."""
    rng = np.random.default_rng(7)

    def noise(data: bytes) -> bytes:
        d = bytearray(data)
        r = rng.random()
        if r < 0.15 and d:
            d[int(rng.integers(len(d)))] ^= 1 << int(rng.integers(8))
        elif r < 0.25 and d:
            del d[int(rng.integers(len(d))):]
        elif r < 0.32:
            d[0:0] = rng.integers(0, 256, int(rng.integers(1, 20))).astype(np.uint8).tobytes()
        elif r < 0.37:
            return b""
        return bytes(d)

    ok = 0
    cur = 0
    for n in range(300):
        new = (cur + 1) % 4
        c = client(board, to_board=noise, to_host=noise)
        c.seq = int(rng.integers(256))
        try:
            c.upload(tables[new])
        except link.NoAnswer:
            pass
        act, _ = board.active()
        assert act in (tables[cur], tables[new]), n
        if act == tables[new]:
            ok += 1
        cur = tables.index(act)
    assert ok >= 290, ok


def test_power_cuts_during_saves_boot_a_complete_table(board, tables):
    """>= 1000 power cuts at a random EEPROM write of an upload (that write leaves
    a random byte): every boot finds a complete valid table, the old or the new."""
    rng = np.random.default_rng(99)
    # How many EEPROM writes one upload takes: the save skips bytes the slot
    # already holds, so count what changed (the header is erased, then written).
    before, image = board.writes, board.eeprom
    client(board).upload(tables[1])
    first = board.writes - before
    assert first == _writes_expected(image, board.eeprom)
    assert first > len(tables[1]) * 0.9
    olds = news = 0
    cur = 1
    for n in range(POWER_CUTS):
        new = (cur + 1 + int(rng.integers(3))) % 4
        image = board.eeprom
        # This save's writes, from a dry run (the tables differ in a few bytes).
        assert board.power_on() == 0
        before = board.writes
        for f in upload_stream(tables[new], n):
            board.feed(f)
        per_upload = board.writes - before
        assert per_upload == _writes_expected(image, board.eeprom), n
        board.eeprom = image
        assert board.power_on() == 0
        # Uniform over the save's writes, or (a third) among its last 12:
        # the slot header, written last.
        cut = int(rng.integers(0, per_upload + 8)) if n % 3 else \
            per_upload - int(rng.integers(0, 12))
        board.fail_after(cut, n + 1)
        for f in upload_stream(tables[new], n):
            board.feed(f)
        board.take()
        assert board.power_on() == 0, n      # boots, with a valid table
        act, src = board.active()
        assert act in (tables[cur], tables[new]), n
        assert src in (link.SRC_FLASH, link.SRC_SLOT0, link.SRC_SLOT1)
        assert decode(act) is not None
        if act == tables[new]:
            news += 1
        else:
            olds += 1
            # The slot of the old table was not touched by the save.
            if src != link.SRC_FLASH:
                k = (src - 1) * 2048
                assert board.eeprom[k:k + 2048] == image[k:k + 2048], n
        cur = tables.index(act)
    assert olds > 100 and news > 5, (olds, news)
    print(f"power cuts {POWER_CUTS}: booted old {olds}, new {news}")


def _writes_expected(old: bytes, new: bytes) -> int:
    """EEPROM byte writes that turn old into new with a save to one slot: the slot
    header erased (to 0xFF) first and written last, table bytes written if changed."""
    (k,) = {i // 2048 for i in range(len(old)) if old[i] != new[i]} or {0}
    slot_old, slot_new = old[k * 2048:(k + 1) * 2048], new[k * 2048:(k + 1) * 2048]
    header = sum(b != 0xFF for b in slot_old[:8]) + sum(b != 0xFF for b in slot_new[:8])
    return header + sum(a != b for a, b in zip(slot_old[8:], slot_new[8:]))


def test_power_cut_before_the_last_save_write_boots_the_previous_table(board, tables):
    """The table is active as soon as the commit is answered and saved in the
    background; a power cut at any EEPROM write of that save but the last (the
    slot header's CRC byte) boots the previous table, untouched in its slot."""
    c = client(board)
    c.upload(tables[1])                  # previous table: slot 0
    image = board.eeprom
    before = board.writes
    c.upload(tables[2])                  # to slot 1, saved right away here
    writes = board.writes - before
    assert writes == _writes_expected(image, board.eeprom)
    for cut in range(0, writes - 1):
        board.eeprom = image
        assert board.power_on() == 0
        board.fail_after(cut, cut + 1)
        for f in upload_stream(tables[2], cut):
            board.feed(f)
        replies = link.FrameParser().feed(board.take())
        # Playable before the save: the commit was answered ok.
        assert replies[-1].payload == bytes([link.OK]), cut
        assert board.dead, cut
        assert board.power_on() == 0
        assert board.active() == (tables[1], link.SRC_SLOT0), cut
        assert board.eeprom[:2048] == image[:2048], cut


class _FakeIdentify:
    """A board that answers identify with a chosen protocol version and hash and
    format hash (the reply laid out by hand, as docs/protocol.md gives it)."""

    def __init__(self, proto: int, proto_hash: int, fmt_hash: int):
        self.proto, self.proto_hash, self.hash = proto, proto_hash, fmt_hash
        self.out = b""
        self.now = 0.0

    def write(self, data: bytes) -> None:
        for f in link.FrameParser().feed(data):
            if f is not None and f.cmd == 0x01:
                payload = struct.pack("<BBHIHBI", 0, self.proto, L.VERSION, self.hash,
                                      2040, 240, self.proto_hash)
                if self.proto == 1:      # version 1 boards: no protocol hash
                    payload = payload[:11] + b"\0"
                self.out += link.encode_frame(f.seq, f.cmd | 0x80, payload)

    def read_some(self, timeout: float) -> bytes:
        out, self.out = self.out, b""
        if not out:
            self.now += timeout
        return out


@pytest.mark.parametrize("proto,proto_hash,fmt_hash,ok", [
    (2, link.PROTO_HASH, L.FORMAT_HASH, True), (1, 0, L.FORMAT_HASH, False),
    (2, link.PROTO_HASH ^ 1, L.FORMAT_HASH, False),
    (2, link.PROTO_HASH, L.FORMAT_HASH ^ 1, False)])
def test_handshake_refuses_other_firmware(proto, proto_hash, fmt_hash, ok):
    fake = _FakeIdentify(proto, proto_hash, fmt_hash)
    c = link.Client(fake, clock=lambda: fake.now)
    if ok:
        assert c.handshake().format_hash == L.FORMAT_HASH
        return
    with pytest.raises(link.VersionMismatch) as exc:
        c.handshake()
    assert "make -C firmware flash" in str(exc.value)


def test_format_hash_follows_the_layout_not_its_comments():
    from hopbot.table import layoutgen

    text = (lh.REPO / layoutgen.SOURCE).read_text()
    base = layoutgen.format_hash(layoutgen.parse(text))
    assert base == L.FORMAT_HASH
    assert layoutgen.format_hash(layoutgen.parse("# note\n" + text.replace(" = ", "="))) \
        == base
    moved = text.replace('name = "idle_frames"', 'name = "idle_frames2"')
    assert layoutgen.format_hash(layoutgen.parse(moved)) != base
    widened = text.replace("capacity = 16384", "capacity = 4096")
    assert layoutgen.format_hash(layoutgen.parse(widened)) != base
