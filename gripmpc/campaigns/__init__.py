"""Campaigns: many randomized handovers of one spec, on one machine or a Ray cluster, with a report.

A wing above :mod:`gripmpc.sim` (which never imports it): ``spec`` (the spec file and the per-run draws),
``engine`` (the process pool and Ray), ``report`` (summary.json, report.html, the case files) and
``benchmark`` (release policies on one population). The shipped specs ``robustness.yaml`` and
``population.yaml`` lie beside these modules.
"""
