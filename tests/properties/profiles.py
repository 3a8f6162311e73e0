"""The Hypothesis profiles of the artefact properties: ``quick`` (make test) and ``long`` (make fuzz), both seeded.

Chosen by FERLCTL_PROPERTIES (default quick); FERLCTL_PROPERTIES_SEED changes the seed (default 28) and
FERLCTL_PROPERTIES_EXAMPLES the examples per property, so a run
is reproduced by its profile and seed, which pytest prints in its header.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, Phase, settings

PROFILE = os.environ.get("FERLCTL_PROPERTIES", "quick")
SEED = int(os.environ.get("FERLCTL_PROPERTIES_SEED", "28"))
#: Examples per property (each property is one reader command on one artefact kind).
EXAMPLES = {"quick": 3, "long": 60}
if "FERLCTL_PROPERTIES_EXAMPLES" in os.environ:  # a sweep of its own size
    EXAMPLES[PROFILE] = int(os.environ["FERLCTL_PROPERTIES_EXAMPLES"])

for name, examples in EXAMPLES.items():
    settings.register_profile(
        name,
        max_examples=examples,
        deadline=None,
        database=None,
        derandomize=False,
        phases=(Phase.explicit, Phase.generate),  # no shrinking: a mutation's description is already small
        suppress_health_check=list(HealthCheck),
        print_blob=True,
    )


def header() -> str:
    """The line pytest prints: which profile and seed this run uses."""
    return f"artefact properties: hypothesis profile {PROFILE} ({EXAMPLES[PROFILE]} examples each), seed {SEED}"
