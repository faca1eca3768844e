"""Controller: reference trajectories and u_ref (reference.py), switching control (switching.py).

Import from the submodules, e.g. ``from zonoftc.controller.reference import SineTrajectory``.
"""
