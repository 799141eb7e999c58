"""The memo of reachable_targets: the same arm asked about the same targets answers from it."""

import numpy as np

from drake_sa.robot import reachability


def test_reachable_targets_remembers_each_answer_per_arm(monkeypatch):
    calls = []

    def fake_ik(plant, ee_frame, q_seed, p_WT, R_WT):
        calls.append((plant, p_WT[0]))
        return np.zeros(7) if p_WT[0] < 1.0 else None  # targets beyond x = 1 m: out of reach

    monkeypatch.setattr(reachability, "solve_target_ik", fake_ik)
    monkeypatch.setattr(reachability, "_REACHABLE", {})
    p_WT = np.array([[0.5, 0.0, 0.1], [1.5, 0.0, 0.1], [0.7, 0.2, 0.1]])
    R_WT = np.tile(np.eye(3), (3, 1, 1))
    q_seed = np.zeros(7)
    first = reachability.reachable_targets("arm A", "ee", q_seed, p_WT, R_WT, ("a.urdf",))
    assert first.tolist() == [True, False, True] and len(calls) == 3
    # Again, and a subset: no IK at all.
    again = reachability.reachable_targets("arm A", "ee", q_seed, p_WT, R_WT, ("a.urdf",))
    subset = reachability.reachable_targets("arm A", "ee", q_seed, p_WT[1:], R_WT[1:],
                                            ("a.urdf",))
    assert again.tolist() == first.tolist() and subset.tolist() == [False, True]
    assert len(calls) == 3
    # Another arm, another seed or another target is asked anew; without a key nothing is kept.
    reachability.reachable_targets("arm B", "ee", q_seed, p_WT[:1], R_WT[:1], ("b.urdf",))
    reachability.reachable_targets("arm A", "ee", q_seed + 0.1, p_WT[:1], R_WT[:1], ("a.urdf",))
    reachability.reachable_targets("arm A", "ee", q_seed, p_WT[:1] + 1e-9, R_WT[:1], ("a.urdf",))
    assert len(calls) == 6
    reachability.reachable_targets("arm A", "ee", q_seed, p_WT, R_WT)
    reachability.reachable_targets("arm A", "ee", q_seed, p_WT, R_WT)
    assert len(calls) == 12
