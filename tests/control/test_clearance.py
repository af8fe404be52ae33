"""The clearance certificate of the whole body (twin/control/clearance.py)."""

import numpy as np

from twin.control.clearance import body_clearance
from twin.model.kinematics import intrinsic_shape
from twin.spec.arm import Arm, Ring
from twin.spec.obstacles import Cylinder, Sphere

rng = np.random.default_rng(7)


def test_certificate_bounds_the_true_clearance_of_the_whole_centerline():
    # certified (coarse grid minus |zeta_hat| h / 2) <= min over an ultra-dense grid, for many
    # random helices, and it is tight to the margin
    arm = Arm(length=10.0, rings=(Ring(inner_radius=0.3, outer_radius=0.4,
                                       helix_angle=np.pi / 8),))
    obs = [Cylinder(center=(1.5, 1.0, 0.0), axis=(0, 0, 1), radius=0.4),
           Sphere(center=(-1.0, 1.0, 6.0), radius=1.0)]
    G = rng.uniform(-5, 0, (100, 3))
    coarse = intrinsic_shape(arm, G, np.linspace(0, 10, 21))
    _, cert = body_clearance(obs, coarse.r, coarse.zeta_hat, 0.4, 10 / 20)
    dense = intrinsic_shape(arm, G, np.linspace(0, 10, 10001))
    true = body_clearance(obs, dense.r, dense.zeta_hat, 0.4, 10 / 10000)[0]
    margin = np.abs(coarse.zeta_hat[:, 0]) * (10 / 20) / 2
    # cert <= true (the guarantee) and true <= sampled = cert + margin (the price)
    assert np.all(cert <= true + 1e-12)
    assert np.all(true <= cert + margin + 1e-12)
