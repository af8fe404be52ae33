"""What a recording says about the run it holds, as JSON-able data: the arm, the twin's
parameters, the versions (docs/formats.md)."""

from __future__ import annotations

import dataclasses
import platform
from collections.abc import Mapping
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from twin.record.writer import encode_json, to_jsonable
from twin.sim import TwinParams
from twin.sim.params import resolved
from twin.spec.arm import Arm
from twin.spec.loads import Loads
from twin.spec.obstacles import (
    free_object_from_dict,
    free_object_to_dict,
    obstacle_from_dict,
    obstacle_to_dict,
)

#: Version of the recording layout described in docs/formats.md (2: loads nested in the
#: twin parameters).
FORMAT_VERSION = "2"
MODEL_ATTACHMENT = "model.xml"
_NS = 1_000_000_000


def arm_to_dict(arm: Arm) -> dict[str, Any]:
    """The ``[arm]`` table of ``arm``: ``twin.spec.arm.arm_from_dict`` rebuilds an equal arm."""
    return {k: v for k, v in dataclasses.asdict(arm).items() if v is not None}


def params_to_dict(params: TwinParams) -> dict[str, Any]:
    """``params`` as JSON-able data; :func:`params_from_dict` rebuilds equal parameters."""
    host = params.host
    d = dataclasses.asdict(dataclasses.replace(params, host=None, mount=None, objects=()))
    d["mount"] = params.mount
    d["loads"] = params.loads.to_dict()
    d["obstacles"] = [obstacle_to_dict(o) for o in params.obstacles]
    if params.objects:
        d["objects"] = [free_object_to_dict(o) for o in params.objects]
    if host is not None:  # a path, or the MJCF text of a host given as an MjSpec
        d["host"] = str(host) if isinstance(host, str | Path) else {"xml": host.to_xml()}
    return to_jsonable(d)


#: Keys of the loads in recordings of format 1 (twin 0.1), where they sat in ``twin.params``.
_FLAT_LOADS = ("gravity", "density", "tip_mass", "tip_force", "tip_moment")


def params_from_dict(data: Mapping[str, Any]) -> TwinParams:
    """Parameters from :func:`params_to_dict` data (also the flat loads of format-1 files)."""
    d = dict(data)
    loads = d.pop("loads", None) or {k: d.pop(k) for k in _FLAT_LOADS if k in d}
    d.pop("mass_per_length", None)  # format 1: never set by twin, gone from TwinParams
    for key in ("gravity", "tip_force", "tip_moment"):
        if loads.get(key) is not None:
            loads[key] = tuple(loads[key])
    d["loads"] = Loads(**loads)
    if d.get("contact_solimp") is not None:
        d["contact_solimp"] = tuple(d["contact_solimp"])
    if d.get("gamma_range") is not None:
        d["gamma_range"] = tuple(tuple(v) if isinstance(v, list) else v for v in d["gamma_range"])
    d["obstacles"] = tuple(obstacle_from_dict(o) for o in d.get("obstacles", ()))
    d["objects"] = tuple(free_object_from_dict(o) for o in d.get("objects", ()))
    if isinstance(d.get("host"), Mapping):
        d["host"] = mujoco.MjSpec.from_string(d["host"]["xml"])
    return TwinParams(**d)


def time_unit(arm: Arm, params: TwinParams) -> dict[str, Any]:
    """What a second of the recording's timeline is (the ``twin.time`` metadata record): real
    seconds for an SI arm (``units = "SI"``), else the time unit the arm's own units imply
    (``sqrt(density unit x length unit^2 / modulus unit)``); with the first bending time scale
    ``tau1`` (docs/physics.md (9.8)) in that unit, the timestep and the joints' damping time."""
    r = resolved(arm, params)
    si = arm.units.strip().upper() == "SI"
    return {"unit": "s" if si else "arm time unit",
            "units": arm.units,
            "meaning": ("real seconds of simulated time" if si else
                        f"the time unit of the arm's {arm.units} units (sqrt(rho L^2 / E) "
                        "in them), not seconds"),
            "tau1": encode_metadata(r["tau1"]), "timestep": encode_metadata(r["timestep"]),
            "damping": encode_metadata(r["damping"])}


def _version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


def versions() -> dict[str, str]:
    """Versions that decide whether a replay must be bitwise (see :mod:`twin.record.replay`),
    with the kernels' backend (``native`` or ``numpy``: the two agree to rounding, not bit for
    bit; docs/benchmarks.md "Kernel backends")."""
    from twin.model import kernels

    return {"twin": _version("twin"), "mujoco": mujoco.__version__, "numpy": np.__version__,
            "mcap": _version("mcap"), "python": platform.python_version(),
            "kernels": kernels.backend_name()}


def encode_metadata(obj: Any) -> str:
    """A metadata value (MCAP metadata are strings): compact JSON."""
    return encode_json(obj).decode("ascii")


def time_ns(t: float) -> int:
    """Log time of a simulated time in the arm's time unit: ``round(t * 1e9)`` (MCAP log times
    are integer nanoseconds; Foxglove shows them as seconds)."""
    return int(round(float(t) * _NS))


__all__ = ["FORMAT_VERSION", "MODEL_ATTACHMENT", "arm_to_dict", "encode_metadata",
           "params_from_dict", "params_to_dict", "time_ns", "time_unit", "versions"]
