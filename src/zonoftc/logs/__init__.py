"""Recorded logs diagnosed offline: :mod:`zonoftc.logs.diagnose` replays a log through the
online monitor and writes what it decided (the ``zonoftc diagnose`` command's work)."""
