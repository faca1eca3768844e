"""Experiments: campaigns (planning, execution, store binding), the results store and reports.

The scenario schema they run lives below the simulator, in :mod:`zonoftc.scenario`.
"""
