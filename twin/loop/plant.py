"""Plants: the physical system a closed-loop controller commands (docs/control.md).

A plant takes an activation command ``Gamma``, lets the arm settle (the loop is quasi-static:
docs/physics.md Sec. 8, the arm is at rest between commands) and returns a
:class:`Measurement`: the tip position, optionally its orientation and the positions of markers
at given reference arclengths ``Z``, with a time stamp. Every plant has the same two methods,
``measure(gamma, markers=()) -> Measurement`` and ``close()``:

* :class:`StaticsPlant`: the loaded statics (docs/physics.md Sec. 8) of an arm and loads that
  need not be the controller's (a perturbed arm of a Monte Carlo, a ``--plant`` scenario); fast.
* :class:`TwinPlant`: the MuJoCo twin of a ``--plant`` scenario (its arm and ``[loads]``), each
  command settled from where the previous one left the arm (docs/twin.md).
* :class:`LivePlant`: a real rig over the line-delimited JSON protocol of docs/control.md
  (:data:`PROTOCOL`) on a TCP socket; twin listens, the rig connects.
* :class:`CallablePlant`: a Python callable, for a user's own code.

Measurement noise (``noise``, length units, seeded by ``seed``) is added by the simulated
plants only: a real rig's measurements are noisy by themselves.

Playing a trajectory (:mod:`twin.loop.tracking`, docs/control.md "Playing a trajectory"): a
plant that can move in time also has ``move(gamma, t, markers=()) -> Measurement``: go from the
previous command to ``gamma`` linearly in time until ``t`` (the play's clock, from 0 at the
first command, where the arm starts at rest in its loaded equilibrium) and measure then, at
rest or not. The twin steps its physical (damped, inertial) model; the statics have no dynamics
(the arm is at each command's equilibrium at once); a rig receives ``t`` in its command; a
callable built with ``timed=True`` is called with ``t``.
"""

from __future__ import annotations

import json
import math
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from twin.errors import LoopError
from twin.lie import exp_so3

#: Name and version of the line protocol of :class:`LivePlant` (docs/control.md).
PROTOCOL = "twin.control/1"
#: Longest line a rig may send (bytes): a measurement is a few hundred.
MAX_LINE = 1 << 20


class PlantError(LoopError):
    """The plant could not deliver a measurement (a rig that hung up or sent nonsense, a
    simulated arm with no equilibrium at the command)."""


@dataclass(frozen=True, eq=False)
class Measurement:
    """One settled measurement of a plant.

    Attributes:
        tip: ``(3,)`` tip position ``r(L)``, in the frame of the scenario's targets.
        t: time stamp in seconds on the plant's clock (simulated time for the twin).
        Z: ``(m,)`` reference arclengths of the markers.
        markers: ``(m, 3)`` marker positions ``r(Z)``.
        orientation: ``(3, 3)`` tip frame (columns ``d1 d2 d3``) or ``None``.
        settled: the plant says it came to rest (a rig that timed out says ``False``).
    """

    tip: np.ndarray
    t: float = 0.0
    Z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    markers: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    orientation: np.ndarray | None = None
    settled: bool = True

    def to_dict(self) -> dict:
        return {"tip": self.tip.tolist(), "t": float(self.t), "Z": self.Z.tolist(),
                "markers": self.markers.tolist(),
                "orientation": None if self.orientation is None else self.orientation.tolist(),
                "settled": bool(self.settled)}

    @classmethod
    def from_dict(cls, d: dict, markers: Sequence[float] = ()) -> Measurement:
        """A measurement from its JSON form (:meth:`to_dict`, or a rig's ``measurement``
        message: ``Z`` defaults to the ``markers`` asked for); a :class:`PlantError` names the
        field that is missing or malformed."""
        def arr(key, shape):
            try:
                a = np.asarray(d[key], dtype=float)
            except (KeyError, TypeError, ValueError):
                raise PlantError(f"measurement: {key!r} missing or not numbers") from None
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise PlantError(f"measurement: {key!r} has shape {a.shape} or non-finite "
                                 f"values, expected finite numbers of shape {shape}")
            return a

        if not isinstance(d, dict):
            raise PlantError("measurement: expected a JSON object")
        tip = arr("tip", (3,))
        Z = np.asarray(d.get("Z", list(markers)), dtype=float).reshape(-1)
        mk = arr("markers", (Z.size, 3)) if Z.size else np.zeros((0, 3))
        R = None if d.get("orientation") is None else arr("orientation", (3, 3))
        t = d.get("t", 0.0)
        if not isinstance(t, int | float) or isinstance(t, bool) or not math.isfinite(t):
            raise PlantError(f"measurement: 't' must be a number of seconds, got {t!r}")
        settled = d.get("settled", True)
        if not isinstance(settled, bool):
            raise PlantError(f"measurement: 'settled' must be true or false, got {settled!r}")
        return cls(tip=tip, t=float(t), Z=Z, markers=mk, orientation=R, settled=settled)


class Plant:
    """The plant interface (module docstring). Subclasses implement :meth:`measure`."""

    #: a short description, recorded with the run
    kind = "plant"

    def measure(self, gamma, markers: Sequence[float] = ()) -> Measurement:
        raise NotImplementedError

    def move(self, gamma, t: float, markers: Sequence[float] = ()) -> Measurement:
        """Move to ``gamma`` linearly in time until ``t`` and measure then (module docstring);
        a plant that cannot move in time says so."""
        raise PlantError(f"the {self.kind} plant cannot play a trajectory in time")

    def close(self, summary: dict | None = None) -> None:
        """Release the plant; ``summary`` is the controller's last word (a rig hears it)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _Noise:
    """Seeded Gaussian measurement noise: ``sigma`` per position component, ``sigma / L``
    radians of rotation about a random axis for the orientation."""

    def __init__(self, sigma: float, seed: int | None, length: float):
        if not (math.isfinite(sigma) and sigma >= 0):
            raise LoopError(f"noise: got {sigma!r}, expected a length >= 0")
        self.sigma, self.length = float(sigma), float(length)
        self.rng = np.random.default_rng(seed)

    def __call__(self, tip, markers, R) -> tuple:
        if self.sigma == 0:
            return tip, markers, R
        tip = tip + self.sigma * self.rng.standard_normal(3)
        markers = markers + self.sigma * self.rng.standard_normal(markers.shape)
        if R is not None:
            R = exp_so3(self.sigma / self.length * self.rng.standard_normal(3)) @ R
        return tip, markers, R


class StaticsPlant(Plant):
    """The loaded statics of ``arm`` under ``loads`` (docs/physics.md Sec. 8) as a plant:
    each command's equilibrium, warm-started from the previous one (the branch a quasi-static
    arm follows), on ``n_steps`` intervals; markers by cubic Hermite interpolation of the nodes
    (``r' = zeta d3``, error ``O(h^4)``). ``noise`` (length) is seeded by ``seed``."""

    kind = "statics"

    def __init__(self, arm, loads, *, noise: float = 0.0, seed: int | None = 0,
                 n_steps: int = 100):
        self.arm, self.loads, self.n_steps = arm, loads, int(n_steps)
        self.noise = _Noise(noise, seed, arm.length)
        self._warm = None
        self.count = 0

    def settle(self, gamma):
        """The noise-free equilibrium at ``gamma`` (:class:`~twin.model.statics.StaticsResult`)."""
        from twin.model.rod import rod_fields
        from twin.model.statics import StaticsError, solve_statics
        from twin.model.strains import NonPhysicalActivation

        g = np.asarray(gamma, dtype=float)
        try:
            st = solve_statics(rod_fields(self.arm, g, self.loads, check=False), self.loads,
                               inextensible=self.arm.inextensible, n_steps=self.n_steps,
                               load_steps=4, warm_start=self._warm)
        except (StaticsError, NonPhysicalActivation) as e:
            raise PlantError(f"plant arm {self.arm.name}: no equilibrium at the command ({e})") \
                from None
        self._warm = st
        return st

    def exact(self, gamma, markers: Sequence[float] = ()) -> Measurement:
        """The measurement without noise (an independent check of a command)."""
        from twin.control.calibrate import _hermite

        st = self.settle(gamma)
        Z = np.asarray(markers, dtype=float).reshape(-1)
        mk = _hermite(st, Z) if Z.size else np.zeros((0, 3))
        self.count += 1
        return Measurement(tip=st.r[-1].copy(), t=float(self.count), Z=Z, markers=mk,
                           orientation=st.D[-1].copy(), settled=True)

    def measure(self, gamma, markers: Sequence[float] = ()) -> Measurement:
        m = self.exact(gamma, markers)
        tip, mk, R = self.noise(m.tip, m.markers, m.orientation)
        return Measurement(tip=tip, t=m.t, Z=m.Z, markers=mk, orientation=R)

    def move(self, gamma, t: float, markers: Sequence[float] = ()) -> Measurement:
        """The statics have no dynamics: the arm is at ``gamma``'s equilibrium at ``t``."""
        m = self.measure(gamma, markers)
        return Measurement(tip=m.tip, t=float(t), Z=m.Z, markers=m.markers,
                           orientation=m.orientation, settled=True)


class TwinPlant(Plant):
    """The MuJoCo twin of ``scenario``'s arm under its ``[loads]`` (and obstacles) as a plant.

    The first command is settled from the chain's static equilibrium (``warm_start``), every
    later one from where the previous settle left the arm (``reset=False``: a physical arm is
    not put back in its rest shape between commands). Markers are read off the twin's
    centerline (joints at uniform ``Z``; straight segments in between). The time stamp is the
    twin's simulated time, accumulated over the settles."""

    kind = "twin"

    def __init__(self, scenario, *, noise: float = 0.0, seed: int | None = 0,
                 segments: int | None = None):
        from twin.sim import Twin, params_from_scenario, settle_options_from_scenario

        self.scenario = scenario
        arm = scenario.arm
        over = {} if segments is None else {"n_segments": int(segments)}
        self.params = params_from_scenario(scenario, **over)
        self.options = settle_options_from_scenario(scenario)
        self.twin = Twin(arm, self.params, np.zeros(arm.n_gamma))
        self.noise = _Noise(noise, seed, arm.length)
        self.t, self.count, self.last = 0.0, 0, None
        self.physical = None  # the physical twin of move() (a trajectory play)
        self._k, self._g, self._rest = 0, None, None

    def exact(self, gamma, markers: Sequence[float] = ()) -> Measurement:
        from twin.sim import TwinUnstable, settle

        first = self.count == 0
        try:
            res = settle(self.twin, np.asarray(gamma, dtype=float), reset=first,
                         warm_start=first, **self.options)
        except TwinUnstable as e:
            raise PlantError(f"plant twin went unstable: {e}") from None
        self.count += 1
        self.t += float(res.sim_time)
        self.last = res
        Z, mk = _markers(res.centerline, self.scenario.arm.length, markers)
        return Measurement(tip=res.tip.copy(), t=self.t, Z=Z, markers=mk,
                           orientation=res.tip_frame.copy(), settled=bool(res.settled))

    def measure(self, gamma, markers: Sequence[float] = ()) -> Measurement:
        m = self.exact(gamma, markers)
        tip, mk, R = self.noise(m.tip, m.markers, m.orientation)
        return Measurement(tip=tip, t=m.t, Z=m.Z, markers=mk, orientation=R, settled=m.settled)

    def move(self, gamma, t: float, markers: Sequence[float] = ()) -> Measurement:
        """The physical twin (:func:`twin.sim.params.physical_params`: the material's damping,
        inertia, drag; the activation driving the springs' rest, docs/physics.md (11.5)), from
        rest in the loaded equilibrium of the first command
        (:func:`twin.loop.trajectory.start_at_rest`), stepped on its own timestep ``h`` up to
        the step nearest ``t``: the activation of each step linear between the previous command
        and ``gamma`` (exactly ``gamma`` at the last step), the springs' rest that of the
        step's activation. ``settled`` is false: the arm is measured as it moves."""
        from twin.loop.trajectory import RestStates, driven_step, start_at_rest
        from twin.sim import TwinUnstable
        from twin.sim.params import physical_params

        g = np.asarray(gamma, dtype=float)
        arm = self.scenario.arm
        if self.physical is None:
            try:
                self.physical = start_at_rest(arm, self.params, physical_params(arm, self.params),
                                              g, self.options)
            except RuntimeError as e:
                raise PlantError(f"plant twin: {e}") from None
            self._g, self._rest = g.copy(), RestStates(arm, self.physical)
        tw = self.physical
        k0, g0 = self._k, self._g
        k1 = max(k0, int(round(float(t) / tw.timestep)))
        try:
            for k in range(k0 + 1, k1 + 1):
                gk = g if k == k1 else g0 + (k - k0) / (k1 - k0) * (g - g0)
                driven_step(tw, gk, self._rest(gk))
        except TwinUnstable as e:
            raise PlantError(f"plant twin went unstable: {e}") from None
        self._k, self._g = k1, g.copy()
        # in the arm's frame, as the measurements at rest
        Z, mk = _markers(tw.arm_nodes(), arm.length, markers)
        tip, frame = tw.arm_tip_pose()
        tip, mk, R = self.noise(tip, mk, frame)
        return Measurement(tip=tip, t=k1 * tw.timestep, Z=Z, markers=mk, orientation=R,
                           settled=False)


def _markers(nodes: np.ndarray, length: float, markers: Sequence[float]):
    """``(Z (m,), points (m, 3))``: the centreline ``nodes (N + 1, 3)`` (equally spaced in the
    reference arc length over ``[0, length]``) at the markers' ``Z``, linear between nodes."""
    Zc = np.linspace(0.0, length, len(nodes))
    Z = np.asarray(markers, dtype=float).reshape(-1)
    return Z, np.stack([np.interp(Z, Zc, nodes[:, i]) for i in range(3)], -1).reshape(-1, 3)


class CallablePlant(Plant):
    """A Python callable ``fn(gamma, markers) -> Measurement | dict | tip (3,)`` as a plant
    (a dict as a rig's ``measurement`` message, docs/control.md). With ``timed=True`` it can
    play a trajectory: :meth:`move` calls ``fn(gamma, markers, t)``."""

    kind = "callable"

    def __init__(self, fn: Callable, *, timed: bool = False):
        self.fn = fn
        self.timed = bool(timed)
        self.t0 = time.monotonic()

    def move(self, gamma, t: float, markers: Sequence[float] = ()) -> Measurement:
        if not self.timed:
            return super().move(gamma, t, markers)
        return self.measure(gamma, markers, t=float(t))

    def measure(self, gamma, markers: Sequence[float] = (), *, t: float | None = None
                ) -> Measurement:
        args = (np.asarray(gamma, dtype=float).copy(), tuple(float(z) for z in markers))
        out = self.fn(*args) if t is None else self.fn(*args, t)
        if isinstance(out, Measurement):
            return out
        now = time.monotonic() - self.t0 if t is None else t
        if isinstance(out, dict):
            return Measurement.from_dict({"t": now, **out}, markers)
        tip = np.asarray(out, dtype=float)
        if tip.shape != (3,) or not np.all(np.isfinite(tip)):
            raise PlantError(f"plant callable returned {out!r}, expected a Measurement, a "
                             "measurement dict or a finite tip (3,)")
        if markers:
            raise PlantError("plant callable returned a tip only, but markers were asked for")
        return Measurement(tip=tip, t=now)


def parse_address(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``[HOST:]PORT`` as ``(host, port)`` (the live view's parser,
    :func:`twin.record.live.parse_address`); a :class:`LoopError` names a bad one."""
    from twin.record.live import LiveUnavailable
    from twin.record.live import parse_address as parse

    try:
        return parse(text, default_host)
    except LiveUnavailable as e:
        raise LoopError(str(e)) from None


class LivePlant(Plant):
    """A rig on the other end of a TCP connection, speaking :data:`PROTOCOL` (docs/control.md):
    one JSON object per line, UTF-8, ``\\n``-terminated.

    twin listens on ``(host, port)`` (port 0: any free one, see :attr:`address`); the rig
    connects and says ``{"type": "hello", "protocol": "twin.control/1", ...}``; twin answers
    with its own ``hello`` (``n_gamma``, ``gamma_min``, ``gamma_max``, ``length``, ``units``);
    then for every command twin sends ``{"type": "command", "seq": k, "gamma": [...],
    "markers": [Z...]}`` and the rig answers ``{"type": "measurement", "seq": k, "tip": [x, y,
    z], "t": seconds, ...}`` once its arm has settled (or ``{"type": "error", "message":
    ...}``). At the end twin sends ``{"type": "done", ...}`` and closes. A trajectory play
    (:meth:`move`) adds ``"t"`` to each command: the time on the play's clock (s from its
    first command) at which to measure, having moved linearly from the previous command; the
    rig answers at once then, at rest or not."""

    kind = "live"

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *, timeout: float = 120.0,
                 info: dict | None = None):
        self.timeout = float(timeout)
        self.info = dict(info or {})
        try:
            self._server = socket.create_server((host, int(port)))
        except OSError as e:
            raise LoopError(f"--live {host}:{port}: cannot listen ({e.strerror or e})") from None
        self.address = self._server.getsockname()[:2]
        self._conn = self._file = None
        self.rig: dict = {}
        self.seq = 0

    def accept(self, timeout: float | None = None) -> dict:
        """Wait for the rig to connect and exchange hellos; returns the rig's hello."""
        self._server.settimeout(self.timeout if timeout is None else timeout)
        try:
            conn, _ = self._server.accept()
        except TimeoutError:
            raise PlantError(f"no rig connected to {self.address[0]}:{self.address[1]} within "
                             f"{self._server.gettimeout():g} s") from None
        conn.settimeout(self.timeout)
        self._conn, self._file = conn, conn.makefile("rb")
        hello = self._read()
        if hello.get("type") != "hello" or hello.get("protocol") != PROTOCOL:
            self._send({"type": "error", "message": f"expected a hello of {PROTOCOL}"})
            raise PlantError(f"rig: expected {{'type': 'hello', 'protocol': {PROTOCOL!r}}}, "
                             f"got {hello!r}"[:300])
        self.rig = hello
        self._send({"type": "hello", "protocol": PROTOCOL, **self.info})
        return hello

    def _send(self, msg: dict) -> None:
        try:
            self._conn.sendall(json.dumps(msg, separators=(",", ":")).encode() + b"\n")
        except OSError as e:
            raise PlantError(f"rig connection lost while sending ({e})") from None

    def _read(self) -> dict:
        try:
            line = self._file.readline(MAX_LINE + 1)
        except TimeoutError:
            raise PlantError(f"rig sent nothing within {self.timeout:g} s") from None
        except OSError as e:
            raise PlantError(f"rig connection lost ({e})") from None
        if not line:
            raise PlantError("rig closed the connection")
        if len(line) > MAX_LINE or not line.endswith(b"\n"):
            raise PlantError(f"rig sent a line longer than {MAX_LINE} bytes")
        try:
            msg = json.loads(line)
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise PlantError(f"rig sent a line that is not JSON ({e})") from None
        if not isinstance(msg, dict):
            raise PlantError("rig sent JSON that is not an object")
        return msg

    def move(self, gamma, t: float, markers: Sequence[float] = ()) -> Measurement:
        return self.measure(gamma, markers, t=float(t))

    def measure(self, gamma, markers: Sequence[float] = (), *, t: float | None = None
                ) -> Measurement:
        if self._conn is None:
            self.accept()
        self.seq += 1
        cmd = {"type": "command", "seq": self.seq,
               "gamma": [float(x) for x in np.asarray(gamma, dtype=float)],
               "markers": [float(z) for z in markers]}
        if t is not None:
            cmd["t"] = t
        self._send(cmd)
        msg = self._read()
        if msg.get("type") == "error":
            raise PlantError(f"rig: {str(msg.get('message', ''))[:300]}")
        if msg.get("type") != "measurement" or msg.get("seq") != self.seq:
            raise PlantError(f"rig: expected the measurement of command {self.seq}, got "
                             f"type {msg.get('type')!r} seq {msg.get('seq')!r}")
        return Measurement.from_dict(msg, markers)

    def close(self, summary: dict | None = None) -> None:
        if self._conn is not None:
            try:
                self._send({"type": "done", **(summary or {})})
            except PlantError:
                pass
            self._file.close()
            self._conn.close()
            self._conn = None
        self._server.close()


__all__ = ["PROTOCOL", "CallablePlant", "LivePlant", "Measurement", "Plant", "PlantError",
           "StaticsPlant", "TwinPlant", "parse_address"]
