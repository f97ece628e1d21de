"""
A campaign and its counterfactual branches
==========================================

A campaign turns a catalogue of runs into the contact dataset: the 1 kHz samples of every
contact, one row per event, and what each reaction would have done from each decision
instant after detection (the counterfactual branches). Here a campaign of two contacts at
one configuration, then every branch of one of them, simulated again and logged.
"""

# %%
# A campaign file names its robot and bench files relative to itself; this one uses the
# package's and keeps the branches short.
import tempfile
from importlib import resources
from pathlib import Path

import matplotlib.pyplot as plt

import prcontact
from prcontact.sim import catalogue, load_inputs, run_event

configs = resources.files("prcontact") / "configs"
work = Path(tempfile.mkdtemp())
campaign_file = work / "two_contacts.toml"
campaign_file.write_text(f"""
name = "two_contacts"
seed = 3
repetitions = 1
robot = "{configs / "imes_3rrr.toml"}"
bench = "{configs / "bench.toml"}"
collisions = ["platform"]
clampings = ["leg2"]
[[configurations]]
name = "centre"
xy = [0.0, 0.0]
[ranges]
speed = [0.3, 0.3]
[counterfactuals]
step = 0.05
horizon = 0.05
duration = 0.3
""")
prcontact.run_campaign(campaign_file, work / "data", progress=False)
data = prcontact.load_dataset(work / "data")
print(data.events[["event_id", "case", "body_part", "detection_delay", "peak_contact_force"]])

# %%
# Each event has one row per decision instant and reaction: the peak and final contact
# force, and when the person was freed (``release_time``, NaN if never).
clamping = data.events.loc[data.events["contact_type"] == "clamping", "event_id"].iloc[0]
rows = data.counterfactuals[data.counterfactuals["event_id"] == clamping]
print(
    rows[
        ["t_after_detection", "reaction", "variant", "peak_force", "final_force", "release_time"]
    ].to_string(index=False)
)

# %%
# The same run, simulated again bit for bit, with the branches of the decision at
# detection logged: the clamping's contact force under every reaction.
inputs = load_inputs(campaign_file)
run = catalogue(inputs.config, inputs.plant, inputs.bench)[clamping]
result = run_event(run, inputs.model, inputs.plant, inputs.bench, inputs.config, 0)
fig, ax = plt.subplots(figsize=(8, 4))
for (reaction, variant), log in result.branch_logs.items():
    label = reaction + (f" ({variant})" if variant else "")
    ax.plot(log["t"], log["contact_force"], label=label)
ax.axhline(result.event["iso_limit"], color="tab:red", ls=":", label="ISO/TS 15066 limit")
ax.set_xlabel("t (s)")
ax.set_ylabel("contact force on the hand (N)")
ax.legend(fontsize=7)
fig.tight_layout()
