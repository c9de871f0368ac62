#!/usr/bin/env python3
"""Conformance of `gonio sim` with the official ROBOTIS DynamixelSDK (dynamixel-sdk==4.1.0).

Run by tests/sdk_conformance.rs against a running `gonio sim` (default rig): pings every ID,
reads model numbers, enables torque, writes a goal and reads Present Position until it arrives,
runs GroupSyncWrite + GroupSyncRead over all axes, a GroupBulkRead and a Fast Sync Read.
Exit 0 and a final "PASS" line on success; "FAIL: ..." and exit 1 otherwise.

The waits for motion are wall-clock deadlines only against a hang: each is an order of
magnitude above what the move needs (under 2 s of rig time), so a loaded machine cannot fail it.
"""
import argparse
import sys
import time

import dynamixel_sdk.port_handler
from dynamixel_sdk import (COMM_SUCCESS, GroupBulkRead, GroupSyncRead, GroupSyncWrite,
                           PacketHandler, PortHandler)

# Against a hang only: every move here takes under 2 s; a loaded machine must not fail the test.
MOTION_DEADLINE_S = 60
# The SDK sizes each reply's timeout as bytes + 2 x LATENCY_TIMER + 2 ms (34 ms with its 16 ms
# default). A reply on the pty needs under 1 ms, but a loaded machine can stall the simulator or
# this script for tens of ms; 100 ms makes the SDK wait ~200 ms, an order of magnitude above
# those stalls. It changes no protocol behaviour, only how long a lost reply is waited for.
dynamixel_sdk.port_handler.LATENCY_TIMER = 100

AXES = [1, 2, 3]
LIGHT = 10
MODELS = {1: 1020, 2: 1020, 3: 1020, LIGHT: 0x6A10}  # XM430-W350 ×3, gonio light controller
TORQUE_ENABLE, LED_ON, READY = 64, 64, 72
PROFILE_ACCELERATION, PROFILE_VELOCITY, GOAL_POSITION = 108, 112, 116
MOVING, PRESENT_POSITION, MODEL_NUMBER = 122, 132, 0


def fail(msg):
    print("FAIL: " + msg, flush=True)
    sys.exit(1)


def signed32(v):
    return v - (1 << 32) if v >= 1 << 31 else v


def le32(v):
    v &= 0xFFFFFFFF
    return [v & 0xFF, (v >> 8) & 0xFF, (v >> 16) & 0xFF, (v >> 24) & 0xFF]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", required=True)
    ap.add_argument("--baud", type=int, default=1000000)
    a = ap.parse_args()
    port = PortHandler(a.port)
    ph = PacketHandler(2.0)
    if not port.openPort():
        fail("cannot open " + a.port)
    if not port.setBaudRate(a.baud):
        fail("SDK refused baud %d" % a.baud)

    def ok(res, err, what):
        if res != COMM_SUCCESS:
            fail("%s: %s" % (what, ph.getTxRxResult(res)))
        if err != 0:
            fail("%s: %s" % (what, ph.getRxPacketError(err)))

    for dxl_id, model in MODELS.items():
        m, res, err = ph.ping(port, dxl_id)
        ok(res, err, "ping %d" % dxl_id)
        if m != model:
            fail("ping %d: model %d, want %d" % (dxl_id, m, model))
        v, res, err = ph.read2ByteTxRx(port, dxl_id, MODEL_NUMBER)
        ok(res, err, "read Model Number of %d" % dxl_id)
        if v != model:
            fail("Model Number of %d: %d, want %d" % (dxl_id, v, model))
    print("ping + model numbers: ok", flush=True)

    found, res = ph.broadcastPing(port)
    if res != COMM_SUCCESS or sorted(found) != sorted(MODELS):
        fail("broadcast ping: %s %s" % (ph.getTxRxResult(res), found))
    print("broadcast ping: ok", sorted(found), flush=True)

    for dxl_id in AXES:
        ok(*ph.write4ByteTxRx(port, dxl_id, PROFILE_ACCELERATION, 100), "profile acc %d" % dxl_id)
        ok(*ph.write4ByteTxRx(port, dxl_id, PROFILE_VELOCITY, 200), "profile vel %d" % dxl_id)
        ok(*ph.write1ByteTxRx(port, dxl_id, TORQUE_ENABLE, 1), "torque on %d" % dxl_id)
        t, res, err = ph.read1ByteTxRx(port, dxl_id, TORQUE_ENABLE)
        ok(res, err, "read torque %d" % dxl_id)
        if t != 1:
            fail("torque of %d reads %d" % (dxl_id, t))
    ok(*ph.write1ByteTxRx(port, LIGHT, LED_ON, 1), "light on")
    print("torque on: ok", flush=True)

    # One goal, polled with Read until it arrives.
    p0, res, err = ph.read4ByteTxRx(port, 2, PRESENT_POSITION)
    ok(res, err, "present 2")
    goal = p0 + 600
    ok(*ph.write4ByteTxRx(port, 2, GOAL_POSITION, goal), "goal 2")
    deadline = time.time() + MOTION_DEADLINE_S
    seen = set()
    while True:
        p, res, err = ph.read4ByteTxRx(port, 2, PRESENT_POSITION)
        ok(res, err, "poll present 2")
        seen.add(p)
        if p == goal:
            break
        if time.time() > deadline:
            fail("ID 2 did not reach %d (at %d)" % (goal, p))
        time.sleep(0.01)
    if len(seen) < 3:
        fail("no intermediate positions seen: %s" % sorted(seen))
    print("goal + present position: ok (%d intermediate readings)" % (len(seen) - 1), flush=True)

    # GroupSyncWrite of all goals, GroupSyncRead of all positions until every axis arrives.
    goals = {1: -900, 2: 1024 + 1200, 3: 2048}
    sw = GroupSyncWrite(port, ph, GOAL_POSITION, 4)
    for dxl_id, g in goals.items():
        if not sw.addParam(dxl_id, le32(g)):
            fail("sync write addParam %d" % dxl_id)
    res = sw.txPacket()
    if res != COMM_SUCCESS:
        fail("sync write: " + ph.getTxRxResult(res))
    sr = GroupSyncRead(port, ph, PRESENT_POSITION, 4)
    for dxl_id in AXES:
        if not sr.addParam(dxl_id):
            fail("sync read addParam %d" % dxl_id)
    deadline = time.time() + MOTION_DEADLINE_S
    reads = 0
    while True:
        res = sr.txRxPacket()
        if res != COMM_SUCCESS:
            fail("sync read: " + ph.getTxRxResult(res))
        reads += 1
        pos = {}
        for dxl_id in AXES:
            if not sr.isAvailable(dxl_id, PRESENT_POSITION, 4):
                fail("sync read: no data for %d" % dxl_id)
            pos[dxl_id] = signed32(sr.getData(dxl_id, PRESENT_POSITION, 4))
        if pos == goals:
            break
        if time.time() > deadline:
            fail("sync goals not reached in %d s: %s vs %s" % (MOTION_DEADLINE_S, pos, goals))
        time.sleep(0.01)
    print("GroupSyncWrite + GroupSyncRead: ok (%d reads)" % reads, flush=True)

    # GroupBulkRead: different addresses and lengths per device.
    br = GroupBulkRead(port, ph)
    for dxl_id, addr, n in [(1, PRESENT_POSITION, 4), (2, MOVING, 1), (3, PRESENT_POSITION, 4),
                            (LIGHT, READY, 1)]:
        if not br.addParam(dxl_id, addr, n):
            fail("bulk read addParam %d" % dxl_id)
    res = br.txRxPacket()
    if res != COMM_SUCCESS:
        fail("bulk read: " + ph.getTxRxResult(res))
    got = (signed32(br.getData(1, PRESENT_POSITION, 4)), br.getData(2, MOVING, 1),
           signed32(br.getData(3, PRESENT_POSITION, 4)), br.getData(LIGHT, READY, 1))
    if got != (goals[1], 0, goals[3], 1):
        fail("bulk read data: %s" % (got,))
    print("GroupBulkRead: ok", got, flush=True)

    # Fast Sync Read (one reply packet for all devices).
    if hasattr(sr, "fastSyncRead"):
        res = sr.fastSyncRead()
        if res != COMM_SUCCESS:
            fail("fast sync read: " + ph.getTxRxResult(res))
        pos = {i: signed32(sr.getData(i, PRESENT_POSITION, 4)) for i in AXES}
        if pos != goals:
            fail("fast sync read data: %s" % pos)
        print("Fast Sync Read: ok", flush=True)

    for dxl_id in AXES:
        ok(*ph.write1ByteTxRx(port, dxl_id, TORQUE_ENABLE, 0), "torque off %d" % dxl_id)
    port.closePort()
    print("PASS", flush=True)


if __name__ == "__main__":
    main()
