"""Write ``recordings/sample_default.mcap``: ``twin simulate`` of ``models/scenarios/default.toml``.

The committed sample pins the recording layout (docs/formats.md) and is replayed by the tests
(``tests/record/test_replay.py``), which check that it verifies bit for bit under the versions
it was made with. Recordings hold no wall-clock data, so re-running this script with the same
versions of twin, MuJoCo and numpy rewrites the same bytes.

    python scripts/make_sample_recording.py [--out recordings/sample_default.mcap]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_BYTES = 2 * 1024 * 1024


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "recordings" / "sample_default.mcap"))
    ap.add_argument("--record-every", type=int, default=1,
                    help="state/scene rate (default 1: every step of the warm-started settle)")
    args = ap.parse_args(argv)
    from twin.cli import main as twin_main

    os.chdir(ROOT)  # the scenario's relative arm path and the stored source path
    code = twin_main(["simulate", "models/scenarios/default.toml", "--record", args.out,
                      "--record-every", str(args.record_every)])
    size = Path(args.out).stat().st_size
    print(f"wrote {args.out} ({size / 1024:.0f} KiB)", file=sys.stderr)
    if size > MAX_BYTES:
        print(f"error: the sample is larger than {MAX_BYTES} bytes", file=sys.stderr)
        return 1
    return 0 if code in (0, 1) else code  # 1: the goal is not met under load (by design)


if __name__ == "__main__":
    sys.exit(main())
