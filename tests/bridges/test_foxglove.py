"""Live Foxglove WebSocket bridge: a loopback client (the ws-protocol, ``websockets``) receives and decodes every
topic; a client that vanishes or lags costs nothing; the run loop keeps going."""

from __future__ import annotations

import asyncio
import json
import struct
import time

import pytest

from clearway.bridges.ros_schemas import TOPICS
from clearway.config import Config

from support.bridges import make_result

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

SUBPROTOCOL = "foxglove.sdk.v1"


async def subscribe_all(url, timeout=5.0):
    ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], open_timeout=timeout)
    channels = {}
    deadline = time.monotonic() + timeout
    while len(channels) < len(TOPICS) and time.monotonic() < deadline:
        msg = json.loads(await asyncio.wait_for(ws.recv(), timeout))
        if msg["op"] == "advertise":
            channels.update({c["id"]: c for c in msg["channels"]})
    await ws.send(json.dumps({"op": "subscribe",
                              "subscriptions": [{"id": i, "channelId": cid} for i, cid in enumerate(channels)]}))
    subs = {i: channels[cid] for i, cid in enumerate(channels)}
    return ws, subs


async def receive(ws, subs, n, timeout=5.0):
    out = []
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        msg = await asyncio.wait_for(ws.recv(), timeout)
        if isinstance(msg, bytes) and msg[0] == 1:
            _, sub, ts = struct.unpack_from("<BIQ", msg)
            out.append((subs[sub], ts, msg[13:]))
    return out


def wait_for(cond, timeout=3.0):
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.02)
    return cond()


def test_endpoint_parsing():
    from clearway.bridges.foxglove_live import parse_endpoint
    from clearway.errors import OutputError

    assert parse_endpoint(None) == ("127.0.0.1", 8765)
    assert parse_endpoint("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_endpoint(":0") == ("127.0.0.1", 0)
    assert parse_endpoint("[::1]:8765") == ("::1", 8765)
    with pytest.raises(OutputError, match="HOST:PORT"):
        parse_endpoint("localhost:port")


def test_loopback_client_receives_every_topic():
    from clearway.bridges import cdr
    from clearway.bridges.stage import build

    stage = build(Config.model_validate({"bridges": {"foxglove": "127.0.0.1:0"}}))
    url = stage.foxglove.url

    async def main():
        ws, subs = await subscribe_all(url)
        try:
            assert {c["topic"]: c["schemaName"] for c in subs.values()} == {t.name("/clearway"): t.datatype
                                                                             for t in TOPICS}
            assert {(c["encoding"], c["schemaEncoding"]) for c in subs.values()} == {("cdr", "ros2msg")}
            await asyncio.to_thread(wait_for, stage.foxglove.wanted)
            for i in range(3):
                stage(make_result(i, i / 10))
            return await receive(ws, subs, 3 * len(TOPICS))
        finally:
            await ws.close()

    got = asyncio.run(main())
    stage.close()
    assert len(got) == 3 * len(TOPICS)
    by_topic = {}
    for channel, ts, payload in got:
        by_topic.setdefault(channel["topic"], []).append((ts, cdr.decoder(channel["schemaName"])(payload)))
    assert {k: len(v) for k, v in by_topic.items()} == {t.name("/clearway"): 3 for t in TOPICS}
    dets = by_topic["/clearway/detections"]
    assert [d.detections[0].results[0].hypothesis.class_id for _, d in dets] == ["person"] * 3
    assert all(ts == d.header.stamp.sec * 10**9 + d.header.stamp.nanosec for ts, d in dets)
    assert json.loads(by_topic["/clearway/decision"][2][1].data)["frame"] == 2


def test_no_client_costs_no_encoding_and_a_vanished_client_is_survived():
    from clearway.bridges.stage import build

    stage = build(Config.model_validate({"bridges": {"foxglove": "127.0.0.1:0"}}))
    for i in range(5):
        stage(make_result(i, i / 10))
    assert stage.no_client == 5 and stage.stats()["encoder"]["submitted"] == 0

    async def connect_and_vanish():
        ws, _ = await subscribe_all(stage.foxglove.url)
        await asyncio.to_thread(wait_for, stage.foxglove.wanted)
        stage(make_result(5, 0.5))
        ws.transport.abort()  # the viewer crashes: no close handshake

    asyncio.run(connect_and_vanish())
    t0 = time.perf_counter()
    for i in range(6, 60):
        stage(make_result(i, i / 10))
    per_frame_ms = (time.perf_counter() - t0) / 54 * 1e3
    assert wait_for(lambda: not stage.foxglove.wanted())
    stats = stage.stats()
    stage.close()
    assert stats["encoder"]["errors"] == 0 and stats["foxglove"]["errors"] == 0
    assert per_frame_ms < 50  # the frame loop only hands frames over


def test_a_slow_encoder_drops_oldest_frames_and_counts_them():
    import threading

    from clearway.bridges.worker import BridgeWorker

    seen, release = [], threading.Event()
    w = BridgeWorker("t", lambda x: (release.wait(5), seen.append(x)), depth=2)
    w.submit(0)
    assert wait_for(lambda: w._queue.empty())  # item 0 is in the (stuck) consumer
    for i in range(1, 20):
        w.submit(i)
    release.set()
    w.close(timeout=5.0)
    assert w.stats.submitted == 20 and w.stats.dropped == 17  # 1 being handled + 2 queued kept
    assert seen == [0, 18, 19]  # the newest frames are kept, the queue never grew
    bad = BridgeWorker("bad", lambda x: 1 / x, depth=4)
    for x in (0, 1, 0):
        bad.submit(x)
    bad.close()
    assert bad.stats.errors == 2 and bad.stats.handled == 1 and "ZeroDivisionError" in bad.stats.last_error
