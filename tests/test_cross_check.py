"""Routing and the paper's enumeration agree on random maps (issue 2's cross-check)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mdpp_opt.errors import UnreachableError
from mdpp_opt.geometry.distances import DistanceMatrix, distance_matrix
from mdpp_opt.instance import Instance
from mdpp_opt.ordering import Problem, Stop
from mdpp_opt.ordering.exact.enumeration import enumerate_orders
from mdpp_opt.ordering.problem import ROUTING_RESOLUTION
from mdpp_opt.ordering.search.routing import routing
from mdpp_opt.readers.json_instance import instance_from_mapping
from tests.random_maps import map_instances


def scaling_slack(cost) -> float:
    """Routing optimises integer costs (longest arc = ROUTING_RESOLUTION units): each arc may
    be off by half a unit, so two routes closer than that are indistinguishable to it."""
    return len(cost) * float(cost.max()) / ROUTING_RESOLUTION


def _reachable_matrix(instance: Instance) -> DistanceMatrix:
    """F of ``instance``; an enclosed pocket is refused correctly and the example rejected
    (``assume``, so hypothesis counts it and keeps looking for maps it can use)."""
    matrix: DistanceMatrix | None
    try:
        matrix = distance_matrix(instance)
    except UnreachableError:
        matrix = None
    assume(matrix is not None)
    assert matrix is not None
    return matrix


@settings(max_examples=220, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=map_instances(max_tasks=6))
def test_routing_matches_enumeration_on_random_maps(data: dict) -> None:
    instance = instance_from_mapping(data)
    matrix = _reachable_matrix(instance)
    k = matrix.size
    ordering = Problem.single(matrix.distances, 0, k - 1)
    exact = enumerate_orders(ordering)
    heuristic = routing(ordering, Stop.within(2).limited(200), bound=False)
    assert sorted(heuristic.sequence[1:-1]) == list(range(1, k - 1))
    assert heuristic.length >= exact.length - 1e-9 * max(1.0, exact.length)
    assert heuristic.length == pytest.approx(
        exact.length, rel=1e-9, abs=scaling_slack(matrix.distances)
    )


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=map_instances(max_tasks=5, closed=True), extra=st.integers(0, 2))
def test_closed_tours_agree_and_return_to_start(data: dict, extra: int) -> None:
    data["tasks"] = data["tasks"] + [data["start"]] * extra  # tasks on the start itself
    instance = instance_from_mapping(data)
    matrix = _reachable_matrix(instance)
    k = matrix.size
    ordering = Problem.single(matrix.distances, 0, k - 1)
    exact = enumerate_orders(ordering)
    heuristic = routing(ordering, Stop.within(2).limited(200), bound=False)
    assert heuristic.length == pytest.approx(
        exact.length, rel=1e-9, abs=scaling_slack(matrix.distances)
    )
    assert matrix.distances[0, k - 1] == 0.0
