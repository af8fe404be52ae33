"""``--live [HOST:]PORT`` (``simulate``, ``validate``, ``view``): stream the running twin to
Foxglove (:mod:`twin.record.live`; needs the ``live`` extra, imported only when given)."""

from __future__ import annotations

import argparse
import sys


def live_address(text: str) -> tuple[str, int]:
    """argparse type: ``[HOST:]PORT`` -> ``(host, port)``."""
    from twin.record.live import LiveUnavailable, parse_address

    try:
        return parse_address(text)
    except LiveUnavailable as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix("--live: ")) from None


def add_live_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--live", metavar="[HOST:]PORT", type=live_address, default=None,
                   help="stream the run to Foxglove over WebSocket while it runs (open "
                        "ws://HOST:PORT in Foxglove; HOST default 127.0.0.1; needs "
                        "pip install 'twin[live]')")


#: Topics no run of a twin command publishes on (a measured run's: twin replay-measured
#: records them, it has no --live), and those only a run with the loaded statics has.
MEASURED_TOPICS = ("/measured/sample", "/measured/scene")
STATICS_TOPICS = ("/statics/centerline",)


def start_live(args: argparse.Namespace, command: str, topics=None, *, statics: bool = True):
    """The :class:`~twin.record.live.LiveServer` of ``--live`` (None without it); says where
    to connect on stderr. Raises ``LiveUnavailable`` (exit 2) before any work. ``topics``:
    the channels to advertise (default: every twin topic but the measured ones, and the
    statics' only when ``statics``)."""
    if getattr(args, "live", None) is None:
        return None
    from twin.record.live import LiveServer
    from twin.record.schemas import TOPIC_SCHEMAS

    if topics is None:
        skip = MEASURED_TOPICS + (() if statics else STATICS_TOPICS)
        topics = [t for t in TOPIC_SCHEMAS if t not in skip]
    host, port = args.live
    server = LiveServer(host, port, topics=topics)
    print(f"twin {command}: live on {server.url} (Foxglove: Open connection)", file=sys.stderr,
          flush=True)
    return server
