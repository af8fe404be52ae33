"""Generate the shipped example of a measured run: SYNTHETIC data, not a physical experiment.

``recordings/measured/si_one_ring_synthetic.csv`` (and the same run as a ROS 2 bag,
``...synthetic.mcap``, with its topic mapping ``...synthetic_ros.toml``) are made by the loaded
statics of ``models/arms/si_one_ring.toml`` with these parameters changed (the "physical" arm
the calibration should find), under gravity along -x (the arm held horizontally), with and
without a 20 g payload at the tip:

* Young's modulus x 1.25 (600 kPa -> 750 kPa);
* helix angle + 4 degrees (22.5 -> 26.5 degrees);
* sector gains 1.18, 0.85, 1.10;
* the base rotated by (0.01, -0.02, 0.005) rad and shifted by (1, 2, -1) mm in the
  motion-capture frame;
* Gaussian marker noise 0.5 mm per component, 5 % of the observations replaced by gross errors
  (lost or swapped markers), fixed seed 0.

Try: ``twin calibrate models/arms/si_one_ring.toml recordings/measured/si_one_ring_synthetic.csv
--fit young,helix_angle,gain,base_pose`` (docs/calibration.md shows the output).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from twin.control.calibrate import apply, parameters, synthetic_run
from twin.record.measured import ros2_mapping, write_ros2_bag
from twin.spec.arm import load_arm
from twin.spec.measured import write_measurements_csv

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "recordings" / "measured"
FIT = ["young", "helix_angle", "gain", "base_pose"]
GRAVITY = (-9.81, 0.0, 0.0)


def truth(arm) -> list[float]:
    r = arm.rings[0]
    return [1.25 * r.young, r.helix_angle + math.radians(4.0), 1.18, 0.85, 1.10,
            0.01, -0.02, 0.005, 0.001, 0.002, -0.001]


def main(out: Path = OUT) -> None:
    arm = load_arm(ROOT / "models" / "arms" / "si_one_ring.toml")
    rng = np.random.default_rng(0)
    G = rng.uniform(-0.5, 0.0, (8, 3))
    G = np.concatenate([G, G])  # every command with and without the payload
    payload = np.r_[np.zeros(8), np.full(8, 0.02)]
    Z = np.array([0.05, 0.1, 0.15, 0.2, 0.25, 0.3])
    t = truth(arm)
    probe = synthetic_run(arm, G[:1], Z, gravity=GRAVITY, payload=0.0)
    true = apply(arm, parameters(arm, probe, FIT), t)[0]
    data = synthetic_run(true, G, Z, markers=[f"m{k + 1}" for k in range(len(Z))], noise=5e-4,
                         seed=0, outliers=0.05, gravity=GRAVITY, payload=payload,
                         base_rotation=t[5:8], base_translation=t[8:], units=arm.units)
    out.mkdir(parents=True, exist_ok=True)
    csv = write_measurements_csv(data, out / "si_one_ring_synthetic.csv")
    text = csv.read_text()
    csv.write_text("# SYNTHETIC data made by scripts/make_measured_example.py (see there for "
                   "the true parameters)\n" + text)
    write_ros2_bag(data, out / "si_one_ring_synthetic.mcap")
    (out / "si_one_ring_synthetic_ros.toml").write_text(
        "# topic mapping of si_one_ring_synthetic.mcap (SYNTHETIC, "
        "scripts/make_measured_example.py)\n" + ros2_mapping(data))
    print(f"wrote {csv} ({data.n_samples} samples, {len(Z)} markers) and the ROS 2 bag")
    print("true parameters: " + ", ".join(f"{p.name} = {v:.6g}" for p, v in
                                          zip(parameters(arm, probe, FIT), t, strict=True)))


if __name__ == "__main__":
    main()
