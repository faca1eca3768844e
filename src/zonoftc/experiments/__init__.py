"""Experiments: scenario schema and paper presets (scenarios.py), campaigns, results store.

Import from the submodules, e.g. ``from zonoftc.experiments.scenarios import load_scenario``.
"""
