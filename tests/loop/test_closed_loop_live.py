"""The live plant's line protocol (twin.loop.plant.LivePlant, docs/control.md): a rig written
here from the documented protocol alone (socket + json, its arm simulated by the loaded
statics of the plant scenario) plays the physical arm over loopback TCP."""

from __future__ import annotations

import json
import socket
import threading

import numpy as np
import pytest

from twin.cli import main
from twin.loop.closed_loop import Controller, ControlSettings, closed_loop
from twin.loop.plant import PROTOCOL, LivePlant
from twin.model.rod import equilibrium
from twin.spec.scenario import load_scenario

SCENARIO = "models/scenarios/default_monte_carlo.toml"
PLANT = "models/scenarios/default_plant.toml"


class Rig(threading.Thread):
    """An independent rig: connects, says hello, answers commands with the plant arm's
    settled tip; ``misbehave`` makes it send a broken line instead of its ``k``-th answer."""

    def __init__(self, port: int, *, misbehave: int | None = None, retry: bool = False):
        super().__init__(daemon=True)
        self.port, self.misbehave, self.retry = port, misbehave, retry
        self.plant = load_scenario(PLANT)
        self.commands, self.received, self.error = [], [], None

    def _connect(self):
        for _ in range(300):
            try:
                return socket.create_connection(("127.0.0.1", self.port), timeout=30)
            except OSError:
                if not self.retry:
                    raise
                threading.Event().wait(0.05)
        raise TimeoutError("no twin listening")

    def run(self):
        try:
            sock = self._connect()
            f = sock.makefile("rwb")
            f.write(json.dumps({"type": "hello", "protocol": PROTOCOL}).encode() + b"\n")
            f.flush()
            self.received.append(json.loads(f.readline()))
            while True:
                line = f.readline()
                if not line:
                    break
                msg = json.loads(line)
                self.received.append(msg)
                if msg["type"] == "done":
                    break
                self.commands.append(msg["gamma"])
                if self.misbehave == len(self.commands):
                    f.write(b"{not json\n")
                    f.flush()
                    continue
                st = equilibrium(self.plant.arm, np.array(msg["gamma"]), self.plant.loads)
                f.write(json.dumps({"type": "measurement", "seq": msg["seq"],
                                    "tip": st.r[-1].tolist(), "t": 0.1 * msg["seq"],
                                    "settled": True}).encode() + b"\n")
                f.flush()
            sock.close()
        except Exception as e:  # reported by the test
            self.error = e


@pytest.fixture(scope="module")
def sc():
    return load_scenario(SCENARIO)


def test_live_rig_closes_the_loop(sc):
    ctl = Controller(sc)
    with LivePlant("127.0.0.1", 0, timeout=30, info={"n_gamma": 3}) as plant:
        rig = Rig(plant.address[1])
        rig.start()
        hello = plant.accept()
        assert hello["protocol"] == PROTOCOL
        res = closed_loop(sc, plant, ControlSettings(), gamma0=ctl.planned)
        plant.close({"goal_met": res.goal_met, "gamma": res.gamma.tolist()})
    rig.join(10)
    assert rig.error is None
    assert res.open_loop_error > sc.twin.tolerance and res.goal_met
    # the rig saw exactly the commands of the history, numbered 1, 2, ...; twin's hello
    # carried its info; the last word is 'done' with the verdict and the final command
    assert rig.received[0] == {"type": "hello", "protocol": PROTOCOL, "n_gamma": 3}
    assert [m["seq"] for m in rig.received[1:-1]] == list(range(1, res.iterations + 1))
    assert np.array_equal(np.array(rig.commands), np.array([s.gamma for s in res.history]))
    assert rig.received[-1]["type"] == "done" and rig.received[-1]["goal_met"] is True
    assert rig.received[-1]["gamma"] == res.gamma.tolist()
    assert [s.measured.t for s in res.history] == [0.1 * k for k in
                                                   range(1, res.iterations + 1)]


def test_a_rig_that_sends_nonsense_stops_the_loop_with_a_cause(sc):
    ctl = Controller(sc)
    with LivePlant("127.0.0.1", 0, timeout=30) as plant:
        rig = Rig(plant.address[1], misbehave=2)
        rig.start()
        plant.accept()
        res = closed_loop(sc, plant, ControlSettings(), gamma0=ctl.planned)
    rig.join(10)
    assert not res.goal_met and res.iterations == 1
    assert res.cause.startswith("plant: rig sent a line that is not JSON")


def test_a_wrong_hello_is_refused(sc):
    from twin.loop.plant import PlantError

    with LivePlant("127.0.0.1", 0, timeout=10) as plant:
        s = socket.create_connection(plant.address)
        s.sendall(b'{"type": "hello", "protocol": "other/9"}\n')
        with pytest.raises(PlantError, match="expected"):
            plant.accept()
        s.close()


def test_twin_control_live_on_the_command_line(capsys, sc):
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    rig = Rig(port, retry=True)
    rig.start()
    code = main(["control", SCENARIO, "--live", f"127.0.0.1:{port}", "--no-record", "--json",
                 "--live-timeout", "60"])
    rig.join(10)
    out = json.loads(capsys.readouterr().out)
    assert rig.error is None and code == 0 and out["goal_met"] is True
    assert out["plant"] == f"live 127.0.0.1:{port}"
    assert rig.received[0]["n_gamma"] == 3 and rig.received[0]["gamma_max"] == [0.0] * 3
