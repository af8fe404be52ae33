"""The MuJoCo digital twin: a clamped rod whose rest configuration follows the activations.

``params`` holds the twin's parameters and what follows from them, ``rest`` maps the intrinsic
strains onto the discrete rod (pure functions), ``build`` makes the model (MjSpec/MJCF),
``twin`` owns the running model and writes the rest configuration every step, ``run`` settles,
plays paths and batches, ``contacts`` reads the contacts. MuJoCo objects stay inside this
package except through :class:`Twin` and the result dataclasses.
"""

from twin.sim.build import build_spec, save_mjcf, to_mjcf
from twin.sim.contacts import Contact, ContactSummary, active_contacts, summarize
from twin.sim.errors import SimError, TwinBuildError, TwinUnstable
from twin.sim.params import (
    TwinParams,
    mass_section,
    params_for_gravity_number,
    params_from_scenario,
    resolved,
    settle_options_from_scenario,
    time_scale,
)
from twin.sim.rest import RestConfig, rest_configuration
from twin.sim.run import PathResult, SettleResult, contact_summary, play_path, settle, settle_batch
from twin.sim.twin import Twin

__all__ = [
    "Contact", "ContactSummary", "PathResult", "RestConfig", "SettleResult", "SimError", "Twin",
    "TwinBuildError", "TwinParams", "TwinUnstable", "active_contacts", "build_spec",
    "contact_summary", "mass_section", "params_for_gravity_number", "params_from_scenario",
    "play_path", "resolved", "rest_configuration", "save_mjcf", "settle", "settle_batch",
    "settle_options_from_scenario", "summarize", "time_scale", "to_mjcf",
]
