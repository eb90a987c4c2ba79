#!/usr/bin/env python3
"""Writes the committed seed corpus of every fuzz target (valid messages and configs).

Run from anywhere: `python3 fuzz/seeds.py`. The wire seeds follow docs/protocol-fanuc.md and
docs/protocol-netft.md; the config seeds are the example cell config and small valid TOML files.
The structured targets (controller, world) get a few fixed pseudo-random byte strings: `arbitrary`
reads any bytes.
"""
import os
import random
import struct

ROOT = os.path.dirname(os.path.abspath(__file__))


def put(target, name, data):
    d = os.path.join(ROOT, "corpus", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def hexb(s):
    return bytes.fromhex(s.replace(" ", ""))


# simple_message frames from the byte table of docs/protocol-fanuc.md.
FANUC = {
    "status": "00000028 0000000D 00000001 00000000 00000001 FFFFFFFF 00000000 00000000 00000000 00000002 00000001",
    "ping": "0000000C 00000001 00000002 00000000",
    "stop_trajectory": "00000040 0000000B 00000002 00000000 FFFFFFFC" + " 00000000" * 12,
    "cart_move": "00000038 00000578 00000002 00000000 00000007 43CE4000 C0500000 42180000 43340000 00000000 C2B40000 41200000 00000000 00000008 00000008",
    "cart_move_reply": "00000018 00000579 00000003 00000002 00000007 0000000B 00003AA9",
    "heartbeat": "00000014 0000057B 00000001 00000000 00000003 0000012C",
    "reset_reply": "00000014 0000057C 00000003 00000002 00000001 00002AF9",
}
cart_state = struct.pack(">iiiii6fii", 48, 1402, 1, 0, 5, 400.0, 0.0, 40.0, 180.0, 0.0, -90.0, 1, 4)
motion_done = struct.pack(">iiiiiii6f", 48, 1405, 1, 0, 4, 0, 0, 400.0, 0.0, 38.5, 180.0, 0.0, -90.0)
for i, (name, h) in enumerate(FANUC.items()):
    put("fanuc_decoder", name, bytes([i * 9]) + hexb(h))
put("fanuc_decoder", "cart_state", bytes([0]) + cart_state)
put("fanuc_decoder", "motion_done", bytes([3]) + motion_done)
put("fanuc_decoder", "stream", bytes([1]) + b"".join(hexb(h) for h in FANUC.values()) + cart_state + motion_done)

# RDT: the netft_rdt target reads `arbitrary` ops, so seeds are record streams it can slice.
def record(rdt, ft, status, counts):
    return struct.pack(">III6i", rdt, ft, status, *counts)

recs = [record(i + 1, 100 + i, 0, [0, 0, -250_000 * i, 0, 0, 0]) for i in range(6)]
put("netft_rdt", "records", b"".join(recs))
put("netft_rdt", "requests", hexb("12 34 00 02 00 00 00 00") + hexb("12 34 00 03 00 00 03 E8"))
put("netft_rdt", "reordered", recs[0] + recs[2] + recs[1] + recs[3] + recs[3])
put("netft_rdt", "saturated", record(1, 1, 0x80020000, [0] * 6) + record(2, 2, 0x00010000, [1] * 6))

# TCP 49151 (selector byte % 5 picks the decoder) and netftapi2.xml.
put("netft_tcp", "readft_cmd", bytes([0]) + bytes(16) + struct.pack(">HH", 0, 1))
put("netft_tcp", "calinfo_cmd", bytes([0, 1]) + bytes(19))
put("netft_tcp", "write_threshold_cmd", bytes([0, 3, 1, 2, 0]) + struct.pack(">bh", -1, 500) + bytes(13))
put("netft_tcp", "readft_reply", bytes([1]) + struct.pack(">HH6h", 0x1234, 0, 10, -20, 300, 0, 1, -1))
put("netft_tcp", "calinfo_reply", bytes([2]) + struct.pack(">HBBII6H", 0x1234, 2, 3, 1_000_000, 1_000_000, *([1] * 6)))
put("netft_tcp", "write_reply", bytes([3]) + struct.pack(">HBB", 0x1234, 2, 0))
page = ("<?xml version=\"1.0\"?>\r\n<netft><runstat>0x80010000</runstat><runrate>7000</runrate>"
        "<cfgnam>Nano17</cfgnam><scfgfu>N</scfgfu><scfgtu>N-m</scfgtu><cfgcpf>1000000</cfgcpf>"
        "<cfgcpt>1000000</cfgcpt><comrdtrate>1000</comrdtrate><comrdtbsiz>1</comrdtbsiz></netft>")
put("netft_tcp", "netftapi2", bytes([4]) + page.encode())
put("netft_tcp", "netftapi2_codes", bytes([4]) + b"<netft><cfgfu>2</cfgfu><cfgtu>4</cfgtu><cfgcpf>1000000</cfgcpf><cfgcpt>1000</cfgcpt><comrdtrate>7000</comrdtrate></netft>")

# Config (selector byte % 4: 0 cell, 1 controller, 2 world, 3 emulator faults).
with open(os.path.join(ROOT, "..", "docs", "cell.example.toml"), "rb") as f:
    put("config", "cell_example", bytes([0]) + f.read())
put("config", "cell_empty", bytes([0]))
put("config", "cell_geometry", bytes([0]) + b"[geometry]\nsite_mm = [400.0, 0.0, 40.0]\nfloor_below_surface_mm = 8.0\n")
put("config", "controller_empty", bytes([1]))
put("config", "controller_limits", bytes([1]) + b"[limits]\ndepth_limit_mm = 5.0\nmax_trial_s = 30.0\n[autonomous]\nstep_mm = 0.2\n")
put("config", "world_empty", bytes([2]))
put("config", "world_faults", bytes([2]) + b"seed = 7\nmax_sim_s = 30.0\n[faults.sensor_link]\nloss_probability = 0.1\n[faults]\nestop_at_s = 2.0\n")

put("config", "emulator_faults", bytes([3]) + b"[robot]\nseed = 1\nreply_delay_ms = 50\nreply_drop_probability = 0.1\nreply_before_execution = false\n")

# Structured targets: a few fixed byte strings.
rng = random.Random(8)
for target, sizes in (("controller", (64, 256, 1024, 4096)), ("world", (64, 128, 256))):
    for n in sizes:
        put(target, f"random_{n}", bytes(rng.randrange(256) for _ in range(n)))
