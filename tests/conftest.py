"""Test-wide settings: offline Drake, deterministic hypothesis profiles for CI and for mutation testing."""

import os

# Tests run offline. Meshcat (localhost only) stays allowed for the replay test. Drake 1.51's Parser registers
# the remote `drake_models` package at construction and throws if `package_map` is not allowed and the
# download cache is empty; allowing it only lets the map exist: gripmpc loads nothing remote.
os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat:package_map")
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import Phase, settings  # noqa: E402

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None)
# Mutation testing (docs/mutation-testing.md): deterministic like CI, no shrinking (a mutant is killed by its
# first counterexample), no database; the control properties cap their examples too (control_checks).
settings.register_profile(
    "mutation",
    parent=settings.get_profile("ci"),
    max_examples=5,
    database=None,
    phases=[Phase.explicit, Phase.generate],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
