"""
The robot model
===============

The IMES 3-RRR robot of the seed paper at one pose: its joint angles, clamping angles,
singularity measures and operational-space mass matrix, then how the clamping angles
close along a motion.
"""

# %%
# Load the robot file that ships with the package. It holds two parameter sets: the
# ``model`` the controller uses and the ``plant`` the simulated robot is built from.
from importlib import resources

import matplotlib.pyplot as plt
import numpy as np

import prcontact
from prcontact.report import draw_robot

robot_file = resources.files("prcontact") / "configs" / "imes_3rrr.toml"
sets = prcontact.load_robot_sets(robot_file)
model = prcontact.RobotModel(sets["model"])

# %%
# The platform pose is ``x = [x, y, phi]`` in m and rad. Inverse kinematics gives every
# joint angle; the clamping angle ``q_cl,i = pi - qp_i`` of each chain is what closes on a
# hand.
x = np.array([0.05, -0.02, np.deg2rad(10.0)])
angles = model.inverse_kinematics(x)
print("active joints (deg):  ", np.degrees(angles.qa).round(2))
print("clamping angles (deg):", np.degrees(angles.q_cl).round(2))
measure = model.singularity_measure(x)
print(f"singularity measures: platform {measure.platform:.2f}, legs {measure.legs:.2f}")
print("M_x (kg, kg m, kg m^2):\n", model.mass_matrix(x).round(3))

# %%
# Every method also takes a batch of poses. Along a straight motion of the platform the
# clamping angles of the three chains change: where one falls below about 50 deg, a hand
# in that chain's wedge would be squeezed.
path = np.linspace([-0.15, 0.0, 0.0], [0.15, 0.0, 0.0], 61)
q_cl = np.degrees(model.inverse_kinematics(path).q_cl)

fig, (scene, curves) = plt.subplots(1, 2, figsize=(9, 4))
draw_robot(model, x, ax=scene)
scene.set_title("the robot at x")
for chain in range(3):
    curves.plot(path[:, 0], q_cl[:, chain], label=f"chain {chain + 1}")
curves.axhline(50.0, color="k", ls=":", label="hazard below")
curves.set_xlabel("platform x (m)")
curves.set_ylabel("clamping angle (deg)")
curves.legend()
fig.tight_layout()
