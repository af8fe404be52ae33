"""``--live``: a running twin streamed to Foxglove over its WebSocket protocol, received by a real
WebSocket client (``websockets``), subscribed, decoded and checked against the schemas."""

import asyncio
import json
import struct
import threading
from pathlib import Path

import pytest

websockets = pytest.importorskip("websockets")
pytest.importorskip("foxglove")

from twin.loop import simulate  # noqa: E402
from twin.record.live import LiveServer, LiveUnavailable, parse_address  # noqa: E402
from twin.record.schemas import TOPIC_SCHEMAS, validate  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SUBPROTOCOL = "foxglove.sdk.v1"  # the SDK 0.30 server accepts this one
WANT = {"/twin/scene", "/tf", "/twin/activation", "/twin/contacts", "/twin/state",
        "/twin/segments", "/twin/centerline", "/log"}


async def _watch(url: str, start: threading.Event, done: threading.Event) -> dict:
    got: dict[str, list] = {}
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:
        channels = {}
        while set(c["topic"] for c in channels.values()) < set(TOPIC_SCHEMAS):
            msg = json.loads(await asyncio.wait_for(ws.recv(), 5))
            if msg["op"] == "advertise":
                channels.update({c["id"]: c for c in msg["channels"]})
        subs = [{"id": i, "channelId": cid} for i, cid in enumerate(channels)]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        by_sub = {s["id"]: channels[s["channelId"]] for s in subs}
        await asyncio.sleep(0.2)  # the server has the subscriptions before the run starts
        start.set()
        while True:
            try:
                raw = await asyncio.wait_for(ws.recv(), 0.5 if done.is_set() else 30)
            except TimeoutError:
                break
            if isinstance(raw, bytes) and raw[0] == 1:  # messageData
                sub, _t = struct.unpack_from("<IQ", raw, 1)
                ch = by_sub[sub]
                got.setdefault(ch["topic"], []).append((ch, json.loads(raw[13:])))
    return got


def test_live_stream_of_a_simulate_run_decodes_against_its_schemas():
    server = LiveServer("127.0.0.1", 0)
    start, done = threading.Event(), threading.Event()
    result = {}

    def run():
        start.wait(10)
        result["res"] = simulate(ROOT / "models/scenarios/fig2b.toml", [-1.0, -0.5, -2.0],
                                 segments=8, statics=False, live=server)
        done.set()

    t = threading.Thread(target=run)
    t.start()
    try:
        got = asyncio.run(_watch(server.url, start, done))
    finally:
        t.join(30)
        server.stop()
    assert result["res"].settled
    assert WANT <= set(got), sorted(got)
    for topic, msgs in got.items():
        ch, first = msgs[0]
        assert ch["encoding"] == "json" and ch["schemaEncoding"] == "jsonschema"
        assert ch["schemaName"] == TOPIC_SCHEMAS[topic]
        validate(first, json.loads(ch["schema"]))  # the advertised schema
        validate(msgs[-1][1], TOPIC_SCHEMAS[topic])  # and the recording's
    gammas = [m["gamma"] for _, m in got["/twin/activation"]]
    assert gammas[-1] == [-1.0, -0.5, -2.0]
    assert {e["id"] for e in got["/twin/scene"][-1][1]["entities"]} >= {"arm"}


def test_live_address_errors():
    assert parse_address("9000") == ("127.0.0.1", 9000)
    assert parse_address("0.0.0.0:0") == ("0.0.0.0", 0)
    with pytest.raises(LiveUnavailable, match="PORT"):
        parse_address("localhost:http")
    with LiveServer("127.0.0.1", 0) as a, pytest.raises(LiveUnavailable, match="cannot serve"):
        LiveServer("127.0.0.1", a.port)


def test_view_saves_the_mjcf_of_the_activation(capsys, tmp_path):
    """``twin view --mjcf``: the saved model's rest pose is the intrinsic shape of the
    activation (nodes on the intrinsic centerline by construction, ~1e-12 L)."""
    import mujoco
    import numpy as np

    from twin.cli import main
    from twin.model.kinematics import intrinsic_shape
    from twin.spec.scenario import load_scenario

    out = tmp_path / "view.xml"
    g = [-1.0, -0.5, -2.0]
    code = main(["view", str(ROOT / "models/scenarios/fig2b.toml"), f"--gamma={g[0]},{g[1]},{g[2]}",
                 "--segments", "8", "--mjcf", str(out), "--json"])
    assert code == 0, capsys.readouterr().err
    data = json.loads(capsys.readouterr().out)
    assert data["mjcf"] == str(out) and data["settled"] is True
    m = mujoco.MjModel.from_xml_path(str(out))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    arm = load_scenario(ROOT / "models/scenarios/fig2b.toml").arm
    tip = intrinsic_shape(arm, np.array(g), np.array([0.0, arm.length])).r[-1]
    assert np.linalg.norm(d.xpos[m.body("tip").id] - tip) < 1e-9 * arm.length


def test_view_errors_and_recording_stream(capsys):
    from twin.cli import main
    from twin.record.reader import open_recording

    sc = str(ROOT / "models/scenarios/fig2b.toml")
    assert main(["view", sc]) == 2 and "nothing to do" in capsys.readouterr().err
    rec = str(ROOT / "recordings/sample_default.mcap")
    assert main(["view", rec, "--mjcf", "x.xml"]) == 2
    capsys.readouterr()
    assert main(["view", rec, "--live", "127.0.0.1:0", "--speed", "1e6", "--hold", "0",
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    expect = sum(1 for m in open_recording(rec).messages()
                 if isinstance(m.data, dict) and m.topic in TOPIC_SCHEMAS)
    assert data["messages"] == expect > 0


def test_view_video_frames_headless(tmp_path):
    """``twin view --video``: offscreen frames of the path (EGL, headless). The frames show the
    arm (not a blank image) and it moves: the first and last frames differ."""
    import os
    import subprocess
    import sys

    import numpy as np

    imageio = pytest.importorskip("imageio.v2")
    out = tmp_path / "f.png"
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "twin", "view",
                           str(ROOT / "models/scenarios/fig2b.toml"), "--gamma=-1,-0.5,-2",
                           "--segments", "6", "--video", str(out), "--json"],
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    if done.returncode == 2 and "no offscreen OpenGL" in done.stderr:
        pytest.skip("no EGL on this machine")
    assert done.returncode == 0, done.stderr
    n = json.loads(done.stdout)["video"]["frames"]
    files = sorted(tmp_path.glob("f_*.png"))
    assert n == len(files) >= 8
    first, last = (np.asarray(imageio.imread(f), dtype=float) for f in (files[0], files[-1]))
    assert np.mean(last.max(axis=-1) > 40) > 0.005  # the arm covers > 0.5% of the frame
    assert np.mean(np.abs(first - last)) > 0.5
