"""The collision-pair policy shared by the checker and the simulator (kinretarget.pair_policy)."""

from __future__ import annotations

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.pair_policy import nearest_carrying_ancestor, read_srdf_pairs, srdf_pairs

# a chain 0 - 1 - 2 - 3 - 4 with a branch 1 - 5; links 2 and 3 carry no geometry (a 3-dof joint's middle links)
PARENT = {1: 0, 2: 1, 3: 2, 4: 3, 5: 1}


def test_links_joined_through_empty_links_are_adjacent() -> None:
    carrying = {0, 1, 4, 5}
    assert nearest_carrying_ancestor(4, PARENT.__getitem__, carrying, 0) == 1  # across 3 and 2
    assert nearest_carrying_ancestor(5, PARENT.__getitem__, carrying, 0) == 1
    assert nearest_carrying_ancestor(1, PARENT.__getitem__, carrying, 0) == 0
    assert nearest_carrying_ancestor(0, PARENT.__getitem__, carrying, 0) is None  # the root has no parent
    # a root without geometry is no one's neighbour
    assert nearest_carrying_ancestor(1, PARENT.__getitem__, {1, 4}, 0) is None


def test_talos_srdf_pairs_are_read_and_used_by_the_checker(robots: dict[str, kr.Robot]) -> None:
    robot = robots["talos"]
    assert robot.spec.collision.srdf
    pairs, n_entries, missing, _ = read_srdf_pairs(str(robot.spec.resolve(robot.spec.collision.srdf)), robot.model)
    assert n_entries >= len(pairs) > 10  # talos' SRDF disables dozens of pairs
    assert all(len(p) == 2 and all(robot.model.existFrame(name) for name in p) for p in pairs)
    assert not any(name in p for p in pairs for name in missing)
    notes: list[str] = []
    assert srdf_pairs(robot, notes) == pairs
    checker = SelfCollision.build(robot)
    checked = {frozenset((p.link_a, p.link_b)) for p in checker.pairs()}
    assert checked and not (checked & pairs)  # no SRDF-disabled pair is checked
    assert checker.removed["srdf"] > 0
