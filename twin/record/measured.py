"""Measured runs in MCAP: twin's own JSON channel, and ROS 2 bags (CDR).

twin's own form is one ``twin.MeasuredSample`` message per sample on ``/measured/sample``
(:func:`write_measured_mcap`, also written by ``twin replay-measured --record``); it needs no
mapping. ROS 2 bags are read into :class:`twin.spec.measured.Measurements` as follows.

A mapping TOML says which topic is what (docs/formats.md "Measured experiments")::

    [ros]
    activation = "/arm/gamma"        # std_msgs/msg/Float64MultiArray: one message per sample
    markers = "/mocap/markers"       # geometry_msgs/msg/PoseArray, one pose per marker ...
    # points = ["/mocap/m1", ...]    # ... or one geometry_msgs/msg/PointStamped topic per marker
    marker_names = ["m1", "m2"]
    marker_Z = [0.1, 0.2]            # reference arc lengths, the arm's units
    # centreline = "/camera/centreline"  # optional PoseArray: centreline points c0, c1, ...
    #                                     (no Z; with or instead of markers/points)
    tip = "/mocap/tip"               # optional geometry_msgs/msg/PoseStamped: tip orientation
    payload = "/arm/payload"         # optional std_msgs/msg/Float64MultiArray (one value)
    units = "si"                     # optional, checked against the arm
    gravity = [0.0, 0.0, -9.81]      # optional, in the arm's base frame, or a topic:
    # gravity = "/arm/gravity"       # geometry_msgs/msg/Vector3Stamped, base frame, per sample

Each activation message opens a sample; the last message of each measurement topic logged
before the next activation message is that sample's measurement (the settled pose); the payload
and a gravity topic are states: their last message before the next activation. The CDR is
decoded by ``mcap_ros2`` (the ``[ros]`` extra), imported only here, when a bag is read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.errors import RecordingError, SpecError
from twin.spec.arm import read_toml
from twin.spec.fields import Table
from twin.spec.measured import Measurements, read_measurements_csv


def _msgdef(fields: str, *dependencies: str) -> str:
    """A message definition in the concatenated form ``ros2 bag record`` stores: its own
    fields, then each message it uses, after a line of 80 ``=``."""
    return "".join([fields] + ["\n" + "=" * 80 + "\nMSG: " + d for d in dependencies])


_HEADER = "std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id"
_TIME = "builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
_XYZ = "float64 x\nfloat64 y\nfloat64 z"
_POSE = "geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation"
_POSE_PARTS = (_POSE, "geometry_msgs/Point\n" + _XYZ,
               "geometry_msgs/Quaternion\n" + _XYZ + "\nfloat64 w")
#: ROS 2 message definitions (the concatenated form ``ros2 bag record`` stores), for writers.
MSGDEFS = {
    "std_msgs/msg/Float64MultiArray": _msgdef(
        "MultiArrayLayout layout\nfloat64[] data",
        "std_msgs/MultiArrayLayout\nMultiArrayDimension[] dim\nuint32 data_offset",
        "std_msgs/MultiArrayDimension\nstring label\nuint32 size\nuint32 stride"),
    "geometry_msgs/msg/PointStamped": _msgdef(
        "std_msgs/Header header\ngeometry_msgs/Point point", _HEADER, _TIME,
        "geometry_msgs/Point\n" + _XYZ),
    "geometry_msgs/msg/Vector3Stamped": _msgdef(
        "std_msgs/Header header\ngeometry_msgs/Vector3 vector", _HEADER, _TIME,
        "geometry_msgs/Vector3\n" + _XYZ),
    "geometry_msgs/msg/PoseArray": _msgdef(
        "std_msgs/Header header\ngeometry_msgs/Pose[] poses", _HEADER, _TIME, *_POSE_PARTS),
    "geometry_msgs/msg/PoseStamped": _msgdef(
        "std_msgs/Header header\ngeometry_msgs/Pose pose", _HEADER, _TIME, *_POSE_PARTS),
}


SAMPLE_TOPIC = "/measured/sample"


def bag_file(path: Path) -> Path:
    """The ``.mcap`` of a ROS 2 bag directory (what ``ros2 bag record`` and rosbags write: a
    ``metadata.yaml`` beside the storage file), or ``path`` itself when it is a file."""
    if not path.is_dir():
        return path
    if not (path / "metadata.yaml").is_file():
        raise SpecError("file", f"{path} is a directory without metadata.yaml: expected a "
                        "measured run file or a ROS 2 bag directory")
    files = sorted(path.glob("*.mcap"))
    if len(files) != 1:
        other = sorted(p.name for p in path.iterdir() if p.name != "metadata.yaml")
        raise SpecError("file", f"{path}: a ROS 2 bag directory with {len(files)} .mcap "
                        f"files ({', '.join(other) or 'none'}); twin reads a bag stored as "
                        "one MCAP file (ros2 bag record -s mcap, without splitting)")
    return files[0]


def read_measurements(path: str | Path, mapping: str | Path | None = None) -> Measurements:
    """A measured run from ``.csv``, from an MCAP file with twin's ``/measured/sample``
    channel, or from an MCAP ROS 2 bag (the file, or its directory) with its ``mapping``
    TOML."""
    path = bag_file(Path(path))
    if path.suffix.lower() == ".csv":
        return read_measurements_csv(path)
    if path.suffix.lower() != ".mcap":
        raise SpecError("file", f"{path}: expected a .csv or .mcap measured run")
    if mapping is None:
        own = read_measured_mcap(path)
        if own is None:
            raise SpecError("mapping", f"{path} has no {SAMPLE_TOPIC} channel: for a ROS 2 "
                            "bag give the mapping TOML that says which topic is what "
                            "(--mapping)")
        return own
    return read_ros2_bag(path, mapping)


def write_measured_mcap(data: Measurements, path: str | Path | None = None, *,
                        recorder=None) -> None:
    """``data`` as ``twin.MeasuredSample`` messages on :data:`SAMPLE_TOPIC` (log times: the
    samples' ``t`` from the first, else one second apart), into a new file at ``path`` or an
    open :class:`~twin.record.writer.Recorder`."""
    from twin.record.writer import Recorder

    if recorder is None:
        with Recorder(path) as rec:
            write_measured_mcap(data, recorder=rec)
        return
    recorder.channel(SAMPLE_TOPIC, "twin.MeasuredSample")
    for i, s in enumerate(data.samples):
        ns = int(round((data.t[i] - data.t[0]) * 1e9)) if data.t is not None else i * 10**9
        msg = {"sample": int(s), "gamma": data.gamma[i].tolist(),
               "gravity": [float(g) for g in data.gravity_of(i)],
               "markers": [{"name": m, "Z": None if np.isnan(data.Z[k]) else float(data.Z[k]),
                            **dict(zip("xyz", data.positions[i, k].tolist(), strict=True))}
                           for k, m in enumerate(data.markers) if data.observed[i, k]]}
        if data.payload is not None:
            msg["payload"] = float(data.payload[i])
        if data.t is not None:
            msg["t"] = float(data.t[i])
        if data.units is not None:
            msg["units"] = data.units
        if data.density is not None:
            msg["density"] = float(data.density)
        if data.fluid_density:
            msg["fluid_density"] = float(data.fluid_density)
        if data.tip_orientation is not None and np.all(np.isfinite(data.tip_orientation[i])):
            msg["tip_orientation"] = data.tip_orientation[i].tolist()  # (w, x, y, z)
        recorder.write(SAMPLE_TOPIC, msg, ns)


def read_measured_mcap(path: str | Path) -> Measurements | None:
    """The run on twin's :data:`SAMPLE_TOPIC` channel, or None if the file has none."""
    import json

    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            msgs = [json.loads(m.data) for _s, _c, m in
                    make_reader(f).iter_messages(topics=[SAMPLE_TOPIC])]
    except FileNotFoundError:
        raise SpecError("file", f"no such file: {path}") from None
    except Exception as e:  # the reader's many error types, named in the message
        raise RecordingError(f"{path}: not a readable MCAP file ({type(e).__name__}: {e})") \
            from None
    if not msgs:
        return None
    names: dict[str, float] = {}
    for m in msgs:
        for mk in m["markers"]:
            names.setdefault(mk["name"], mk["Z"])
    idx = {n: k for k, n in enumerate(names)}
    pos = np.full((len(msgs), len(names), 3), np.nan)
    for i, m in enumerate(msgs):
        for mk in m["markers"]:
            pos[i, idx[mk["name"]]] = (mk["x"], mk["y"], mk["z"])
    first = msgs[0]
    grav = np.array([m.get("gravity", (0.0, 0.0, 0.0)) for m in msgs], dtype=float)
    same = bool(np.all(grav == grav[0]))  # one gravity for the run, else sample by sample
    tipq = np.array([m.get("tip_orientation", [np.nan] * 4) for m in msgs], dtype=float) \
        if any("tip_orientation" in m for m in msgs) else None
    return Measurements(
        gamma=np.array([m["gamma"] for m in msgs], dtype=float), markers=tuple(names),
        Z=np.array([np.nan if z is None else z for z in names.values()], dtype=float),
        positions=pos,
        payload=np.array([m["payload"] for m in msgs]) if "payload" in first else None,
        t=np.array([m["t"] for m in msgs]) if "t" in first else None,
        gravity=tuple(float(g) for g in grav[0]) if same else (0.0, 0.0, 0.0),
        sample_gravity=None if same else grav, tip_orientation=tipq,
        units=first.get("units"), density=first.get("density"),
        fluid_density=float(first.get("fluid_density", 0.0)),
        samples=tuple(int(m["sample"]) for m in msgs), source=str(path))


def _mapping(mapping: str | Path) -> dict:
    doc = read_toml(Path(mapping))
    t = Table(doc.get("ros", {}), "ros", str(mapping))
    if "ros" not in doc:
        raise t.error("ros", "missing [ros] table")
    def opt(key):
        return t.string(key) if t.has(key) else t.raw(key, None)

    m = {"activation": t.string("activation"), "markers": opt("markers"),
         "points": t.raw("points", None), "names": t.raw("marker_names", None),
         "Z": t.vector("marker_Z", () if t.has("centreline") else ...), "tip": opt("tip"),
         "centreline": opt("centreline"),
         "payload": opt("payload"), "units": opt("units"),
         "gravity": t.raw("gravity", None) if isinstance(t.raw("gravity", None), str) else
         t.vector("gravity", (0.0, 0.0, 0.0), size=3)}
    t.reject_unknown()
    if (m["markers"] is not None and m["points"] is not None) or not (
            m["markers"] or m["points"] or m["centreline"]):
        raise t.error("markers", "give one of markers (a PoseArray topic) or points (one "
                      "PointStamped topic per marker), and/or centreline (a PoseArray topic)")
    if m["points"] is not None and (not isinstance(m["points"], list) or
                                    len(m["points"]) != len(m["Z"])):
        raise t.error("points", f"expected one topic per marker_Z ({len(m['Z'])})")
    names = m["names"] or [f"m{k}" for k in range(len(m["Z"]))]
    if len(names) != len(m["Z"]):
        raise t.error("marker_names", f"got {len(names)} names for {len(m['Z'])} markers")
    m["names"] = tuple(str(x) for x in names)
    return m


def _decode(path: Path, topics: list[str]) -> dict[str, list]:
    """``topic -> [(log_time_ns, message)]`` in log-time order, CDR decoded by mcap_ros2."""
    try:
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:
        raise RecordingError("reading ROS 2 bags needs the [ros] extra: pip install "
                             "'twin[ros]' (mcap-ros2-support)") from None
    from mcap.reader import make_reader

    out: dict[str, list] = {t: [] for t in topics}
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _s, ch, msg, ros in reader.iter_decoded_messages(topics=topics,
                                                                 log_time_order=True):
                out[ch.topic].append((msg.log_time, ros))
    except FileNotFoundError:
        raise SpecError("file", f"no such file: {path}") from None
    except Exception as e:  # the decoder's many error types, named in the message
        raise RecordingError(f"{path}: cannot decode the ROS 2 bag ({type(e).__name__}: "
                             f"{e})") from None
    for t, msgs in out.items():
        if not msgs:
            raise RecordingError(f"{path}: topic {t!r} is missing or empty (the mapping names "
                                 "it)")
    return out


def _last_before(msgs: list, start: int, stop: float):
    """The last message logged in ``[start, stop)``, or None."""
    best = None
    for t, m in msgs:
        if start <= t < stop:
            best = m
    return best


def read_ros2_bag(path: str | Path, mapping: str | Path) -> Measurements:
    """A measured run from a ROS 2 bag in MCAP (module docstring for the rules)."""
    path, m = Path(path), _mapping(mapping)
    marker_topics = [m["markers"]] if m["markers"] else list(m["points"] or [])
    marker_topics += [m["centreline"]] if m["centreline"] else []
    g_topic = m["gravity"] if isinstance(m["gravity"], str) else None
    topics = [m["activation"], *marker_topics,
              *(x for x in (m["tip"], m["payload"], g_topic) if x)]
    msgs = _decode(path, topics)
    acts = msgs[m["activation"]]
    K = len(m["Z"])
    S = len(acts)
    gamma, pos = [], np.full((S, K, 3), np.nan)
    payload = np.zeros(S) if m["payload"] else None
    tipq = np.full((S, 4), np.nan) if m["tip"] else None
    grav = _states(msgs[g_topic], acts, path, g_topic) if g_topic else None
    for i, (t0, a) in enumerate(acts):
        gamma.append([float(x) for x in a.data])
        t1 = acts[i + 1][0] if i + 1 < S else np.inf
        if m["markers"]:
            pa = _last_before(msgs[m["markers"]], t0, t1)
            if pa is not None:
                if len(pa.poses) != K:
                    raise RecordingError(f"{path}: {m['markers']} message {i} has "
                                         f"{len(pa.poses)} poses, the mapping {K} markers")
                pos[i] = [[p.position.x, p.position.y, p.position.z] for p in pa.poses]
        elif m["points"]:
            for k, topic in enumerate(m["points"]):
                pt = _last_before(msgs[topic], t0, t1)
                if pt is not None:
                    pos[i, k] = (pt.point.x, pt.point.y, pt.point.z)
        if m["payload"]:
            pl = _last_before(msgs[m["payload"]], 0, t1)
            payload[i] = float(pl.data[0]) if pl is not None else 0.0
        if m["tip"]:
            ps = _last_before(msgs[m["tip"]], t0, t1)
            if ps is not None:
                q = ps.pose.orientation
                tipq[i] = (q.w, q.x, q.y, q.z)
    if m["centreline"]:
        pos = _centreline(msgs[m["centreline"]], acts, pos)
    if len({len(g) for g in gamma}) != 1:
        raise RecordingError(f"{path}: activation messages of different lengths")
    bad = np.argwhere(~np.isfinite(np.array(gamma)))
    if bad.size:
        raise RecordingError(f"{path}: {m['activation']} message {bad[0][0]}: activation "
                             f"{bad[0][1]} is not finite")
    C = pos.shape[1] - K  # centreline points: c0, c1, ... without a reference arc length
    names = m["names"] + tuple(f"c{j}" for j in range(C))
    part = np.argwhere(np.isfinite(pos).any(-1) & ~np.isfinite(pos).all(-1))
    if part.size:  # NaN in all three: not seen (as a PoseArray writes it); in some: broken
        i, k = part[0]
        raise RecordingError(f"{path}: marker {names[k]!r} in sample {i} has a non-finite "
                             "coordinate")
    return Measurements(gamma=np.array(gamma), markers=names,
                        Z=np.concatenate([np.asarray(m["Z"], float), np.full(C, np.nan)]),
                        positions=pos, payload=payload,
                        t=np.array([t for t, _ in acts], dtype=float) * 1e-9,
                        tip_orientation=tipq, sample_gravity=grav,
                        gravity=(0.0, 0.0, 0.0) if g_topic else m["gravity"], units=m["units"],
                        source=str(path))


def _centreline(msgs: list, acts: list, pos: np.ndarray) -> np.ndarray:
    """``pos`` with the centreline points appended: the poses of the last message logged in
    each sample's window, as many as the longest message has (NaN past a shorter one's)."""
    got = [_last_before(msgs, t0, acts[i + 1][0] if i + 1 < len(acts) else np.inf)
           for i, (t0, _) in enumerate(acts)]
    C = max((len(c.poses) for c in got if c is not None), default=0)
    out = np.full((len(acts), C, 3), np.nan)
    for i, c in enumerate(got):
        if c is not None:
            out[i, :len(c.poses)] = [[p.position.x, p.position.y, p.position.z]
                                     for p in c.poses]
    return np.concatenate([pos, out], axis=1)


def _states(msgs: list, acts: list, path: Path, topic: str) -> np.ndarray:
    """``(S, 3)`` gravity per sample from a ``Vector3Stamped`` topic: its last message logged
    before the next activation message (a state, like the payload); finite, and given by
    the first sample."""
    out = np.empty((len(acts), 3))
    for i in range(len(acts)):
        t1 = acts[i + 1][0] if i + 1 < len(acts) else np.inf
        v = _last_before(msgs, 0, t1)
        if v is None:
            raise RecordingError(f"{path}: {topic} has no message before sample {i}'s end "
                                 "(gravity unknown there)")
        out[i] = (v.vector.x, v.vector.y, v.vector.z)
        if not np.all(np.isfinite(out[i])):
            raise RecordingError(f"{path}: {topic} gives a non-finite gravity at sample {i}")
    return out


def write_ros2_bag(data: Measurements, path: str | Path, *, period_ns: int = 100_000_000,
                   points: bool = False) -> Path:
    """Write ``data`` as a ROS 2 bag (mcap_ros2's writer): activations, then the markers
    (one PoseArray, or a PointStamped topic per marker with ``points``) 1 ms later; the
    mapping for it is :func:`ros2_mapping`. Unobserved markers in a PoseArray are NaN; as
    points they are not published."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        sch = {k: w.register_msgdef(k, v) for k, v in MSGDEFS.items()  # as before without
               if k != "geometry_msgs/msg/Vector3Stamped" or data.sample_gravity is not None}
        for i in range(data.n_samples):
            t = i * period_ns
            hdr = {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "mocap"}
            w.write_message("/arm/gamma", sch["std_msgs/msg/Float64MultiArray"],
                            {"layout": {"dim": [], "data_offset": 0},
                             "data": [float(g) for g in data.gamma[i]]}, log_time=t,
                            publish_time=t)
            if data.sample_gravity is not None:
                w.write_message("/arm/gravity", sch["geometry_msgs/msg/Vector3Stamped"],
                                {"header": hdr, "vector": dict(zip("xyz", map(
                                    float, data.sample_gravity[i]), strict=True))},
                                log_time=t, publish_time=t)
            if data.payload is not None:
                w.write_message("/arm/payload", sch["std_msgs/msg/Float64MultiArray"],
                                {"layout": {"dim": [], "data_offset": 0},
                                 "data": [float(data.payload[i])]}, log_time=t, publish_time=t)
            lab = np.isfinite(data.Z)  # markers; the others: centreline points (PoseArray)
            xyz = [dict(zip("xyz", map(float, p), strict=True)) for p in data.positions[i]]
            poses = [{"position": p, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
                     for p in xyz]
            if not lab.all():
                w.write_message("/camera/centreline", sch["geometry_msgs/msg/PoseArray"],
                                {"header": hdr, "poses": [poses[k] for k in np.flatnonzero(
                                    ~lab & data.observed[i])]}, log_time=t + 10**6,
                                publish_time=t + 10**6)
            if points:
                for k in np.flatnonzero(lab & data.observed[i]):
                    w.write_message(f"/mocap/{data.markers[k]}",
                                    sch["geometry_msgs/msg/PointStamped"],
                                    {"header": hdr, "point": xyz[k]}, log_time=t + 10**6,
                                    publish_time=t + 10**6)
            elif lab.any():
                w.write_message("/mocap/markers", sch["geometry_msgs/msg/PoseArray"],
                                {"header": hdr, "poses": [poses[k] for k in np.flatnonzero(
                                    lab)]}, log_time=t + 10**6, publish_time=t + 10**6)
            q = None if data.tip_orientation is None else data.tip_orientation[i]
            if q is not None and np.all(np.isfinite(q)):  # position not read: the origin
                w.write_message("/mocap/tip", sch["geometry_msgs/msg/PoseStamped"],
                                {"header": hdr, "pose": {
                                    "position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                    "orientation": dict(zip("wxyz", map(float, q),
                                                            strict=True))}},
                                log_time=t + 10**6, publish_time=t + 10**6)
        w.finish()
    return path


def ros2_mapping(data: Measurements, *, points: bool = False) -> str:
    """The mapping TOML of a bag written by :func:`write_ros2_bag`."""
    lab = np.isfinite(data.Z)
    marks = [m for m, ok in zip(data.markers, lab, strict=True) if ok]
    lines = ["[ros]", 'activation = "/arm/gamma"']
    if points and marks:
        topics = ", ".join(f'"/mocap/{m}"' for m in marks)
        lines.append(f"points = [{topics}]")
    elif marks:
        lines.append('markers = "/mocap/markers"')
    if not lab.all():
        lines.append('centreline = "/camera/centreline"')
    if marks:
        lines += [f"marker_names = [{', '.join(f'{chr(34)}{m}{chr(34)}' for m in marks)}]",
                  f"marker_Z = [{', '.join(repr(float(z)) for z in data.Z[lab])}]"]
    if data.payload is not None:
        lines.append('payload = "/arm/payload"')
    if data.tip_orientation is not None:
        lines.append('tip = "/mocap/tip"')
    if data.units is not None:
        lines.append(f'units = "{data.units}"')
    if data.sample_gravity is not None:
        lines.append('gravity = "/arm/gravity"')
    elif any(data.gravity):
        lines.append(f"gravity = [{', '.join(repr(float(g)) for g in data.gravity)}]")
    return "\n".join(lines) + "\n"


__all__ = ["MSGDEFS", "SAMPLE_TOPIC", "read_measured_mcap", "read_measurements", "read_ros2_bag",
           "bag_file", "ros2_mapping", "write_measured_mcap", "write_ros2_bag"]
