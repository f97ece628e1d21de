"""
A clamping on the simulated bench
=================================

Run one scenario of the package on the MuJoCo bench: the robot closes chain 1 on a hand,
the momentum observer estimates the external force from encoders and motor torques, the
stack detects the contact and opens the structure. The robot side sees only what a real
robot measures; the truth is logged beside it.
"""

# %%
# The scenario file names the motion, the body part and the reaction; the bench file
# the sensors, drives and model error.
from importlib import resources

import matplotlib.pyplot as plt
import numpy as np

import prcontact
from prcontact.sim import policy_for, summarize

configs = resources.files("prcontact") / "configs"
scenario, reaction = prcontact.load_scenario(configs / "scenarios" / "clamping_chain1.toml")
sets = prcontact.load_robot_sets(configs / "imes_3rrr.toml")
bench = prcontact.load_bench(configs / "bench.toml")
log = prcontact.run_scenario(
    scenario, sets["model"], sets["plant"], bench, policy_for(reaction, bench.stack.dt)
)
summary = summarize(log)
for key in ("first_contact_s", "detection_s", "peak_contact_force_N", "peak_iso_ratio"):
    print(f"{key:24s} {summary[key]:.3f}")

# %%
# The observer's estimate against the true external force on the platform, and the
# contact force on the hand against its ISO/TS 15066 quasi-static limit.
frame = log.frame()
t = frame["t"].to_numpy()
fig, (forces, contact) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
for axis, colour in (("x", "tab:blue"), ("y", "tab:orange")):
    forces.plot(t, frame[f"F_ext_true_{axis}"], color=colour, label=f"F_ext {axis} (true)")
    forces.plot(t, frame[f"F_ext_hat_{axis}"], color=colour, ls="--", label=f"F_ext_hat {axis}")
forces.set_ylabel("force (N)")
forces.legend(fontsize=8, ncol=2)
contact.plot(t, frame["contact_force"], color="tab:purple", label="contact force")
touching = frame["iso_ratio"] > 0
limit = float(np.median(frame.loc[touching, "contact_force"] / frame.loc[touching, "iso_ratio"]))
contact.axhline(limit, color="tab:red", ls=":", label="ISO/TS 15066 limit")
detected = t[frame["contact_detected"].to_numpy()]
if len(detected):
    for ax in (forces, contact):
        ax.axvline(detected[0], color="k", lw=0.8)
contact.set_xlabel("t (s)")
contact.set_ylabel("force (N)")
contact.legend(fontsize=8)
fig.tight_layout()
