"""An example rig for ``twin control --live``: the other end of the line protocol of
docs/control.md ("Connecting a real rig").

twin listens; this client connects, says hello, and answers every command with a measurement
once its arm has settled. Replace :func:`settle_and_measure` with your rig's code (send the
activations to the valves or motors, wait until the arm is at rest, read the motion-capture
markers); as shipped it simulates a plant scenario's arm with twin's loaded statics, so the
whole loop can be tried on one machine:

    twin control models/scenarios/default_monte_carlo.toml --live 127.0.0.1:5599 &
    python scripts/control_rig_example.py 127.0.0.1:5599 \\
        --simulate models/scenarios/default_plant.toml --noise 0.01

Only the standard library is needed for the protocol itself (socket, json).
"""

from __future__ import annotations

import argparse
import json
import socket
import sys
import time

PROTOCOL = "twin.control/1"


def make_simulated_rig(plant_toml: str, noise: float, seed: int):
    """``settle_and_measure(gamma, markers) -> dict`` of a simulated arm (twin's loaded
    statics of ``plant_toml``'s arm under its [loads], Gaussian noise of ``noise``)."""
    import numpy as np

    from twin.control.calibrate import _hermite
    from twin.model.rod import equilibrium
    from twin.spec.scenario import load_scenario

    sc = load_scenario(plant_toml)
    rng = np.random.default_rng(seed)
    t0 = time.monotonic()

    def settle_and_measure(gamma, markers):
        st = equilibrium(sc.arm, np.asarray(gamma, dtype=float), sc.loads, n_steps=200)
        tip = st.r[-1] + noise * rng.standard_normal(3)
        mk = _hermite(st, np.asarray(markers, dtype=float)) if markers else np.zeros((0, 3))
        mk = mk + noise * rng.standard_normal(mk.shape)
        return {"tip": tip.tolist(), "markers": mk.tolist(), "Z": list(markers),
                "orientation": st.D[-1].tolist(), "t": time.monotonic() - t0,
                "settled": True}

    return settle_and_measure


def serve(address: str, settle_and_measure, *, name: str = "example rig",
          retry_s: float = 10.0) -> dict:
    """Connect to twin at ``HOST:PORT`` and answer its commands until it says ``done``;
    returns its ``done`` message (``goal_met``, ``gamma``)."""
    host, _, port = address.rpartition(":")
    deadline = time.monotonic() + retry_s
    while True:  # twin may still be planning before it listens
        try:
            sock = socket.create_connection((host or "127.0.0.1", int(port)), timeout=30)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
    f = sock.makefile("rwb")

    def send(msg):
        f.write(json.dumps(msg).encode() + b"\n")
        f.flush()

    send({"type": "hello", "protocol": PROTOCOL, "name": name})
    hello = json.loads(f.readline())
    print(f"rig: connected to twin ({hello.get('scenario')}, {hello.get('n_gamma')} "
          "activations)", file=sys.stderr)
    while True:
        line = f.readline()
        if not line:
            raise ConnectionError("twin closed the connection without 'done'")
        msg = json.loads(line)
        if msg["type"] == "done":
            sock.close()
            return msg
        if msg["type"] != "command":
            continue
        try:
            out = settle_and_measure(msg["gamma"], msg.get("markers", []))
        except Exception as e:  # tell twin, which stops the loop with this as its cause
            send({"type": "error", "seq": msg["seq"], "message": str(e)})
            continue
        send({"type": "measurement", "seq": msg["seq"], **out})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("address", help="HOST:PORT twin control --live listens on")
    ap.add_argument("--simulate", metavar="PLANT.toml", required=True,
                    help="simulate this scenario's arm (replace settle_and_measure for a rig)")
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    done = serve(args.address, make_simulated_rig(args.simulate, args.noise, args.seed))
    print(f"rig: twin says goal_met = {done.get('goal_met')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
