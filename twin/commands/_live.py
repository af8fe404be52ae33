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


def start_live(args: argparse.Namespace, command: str):
    """The :class:`~twin.record.live.LiveServer` of ``--live`` (None without it); says where
    to connect on stderr. Raises ``LiveUnavailable`` (exit 2) before any work."""
    if getattr(args, "live", None) is None:
        return None
    from twin.record.live import LiveServer

    host, port = args.live
    server = LiveServer(host, port)
    print(f"twin {command}: live on {server.url} (Foxglove: Open connection)", file=sys.stderr,
          flush=True)
    return server
