"""The joint-consistency test: sound for healthy counters, alarms on a departure."""

import numpy as np

from zonoftc.detection.joint_consistency import joint_consistency


def test_joint_consistency_is_sound_and_detects_a_departure():
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.5, 1.5, 500)
    e_h = rng.uniform(-1, 1, 500) * 0.0105  # healthy counting errors below the resolutions
    e_e = rng.uniform(-1, 1, 500) * 3.14e-5
    for qi, a, b in zip(q, e_h, e_e, strict=True):
        ok, lo, hi = joint_consistency(qi + a, qi + b, 0.011, 3.2e-5)
        assert ok and lo <= 0.0 <= hi
    ok, lo, hi = joint_consistency(0.5 + 0.012, 0.5, 0.011, 3.2e-5)  # hall frozen 12 mrad off
    assert not ok and lo > 0.0
