"""Property tests of the geometry pipeline on random maps (hypothesis).

The fast F (reflex corners, tangency, occluders, wall grid, Dijkstra from terminals) must equal
the brute-force F (every free-space vertex, every pair tested by shapely); every expanded path
must have the length F says and keep its clearance; scaling the map must scale F.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mdpp_opt.errors import InstanceError
from mdpp_opt.generate import generate_instance
from mdpp_opt.geometry.distances import terminal_distances
from mdpp_opt.geometry.freespace import build_free_space
from mdpp_opt.readers.json_instance import instance_from_mapping
from tests.geometry_support import (
    assert_same_f,
    brute_force_f,
    check_paths,
    float_maps,
    scaled,
    settle_instance,
)
from tests.random_maps import map_instances

SETTINGS = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
SLOW = settings(
    max_examples=1500,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def _grid_instance(data: dict):
    """The integer-grid map of ``tests.random_maps`` (touching, shared edges, on-edge points)."""
    instance = instance_from_mapping(data)
    try:
        free = build_free_space(instance)
    except InstanceError:
        # The strategy only keeps points out of obstacle interiors; merged margins are refused
        # correctly, and that path has its own tests. Rejected, so hypothesis counts it.
        free = None
    assume(free is not None)
    return instance, free


def _fast_equals_brute_on_grid(data: dict) -> None:
    instance, free = _grid_instance(data)
    terminals = np.asarray(instance.terminals, dtype=float)
    fast = terminal_distances(free, terminals)
    assert_same_f(fast.distances, brute_force_f(free, terminals))
    check_paths(instance, fast)


def _fast_equals_brute_on_floats(kwargs: dict) -> None:
    instance, free = settle_instance(**kwargs)
    terminals = np.asarray(instance.terminals, dtype=float)
    fast = terminal_distances(free, terminals)
    assert_same_f(fast.distances, brute_force_f(free, terminals))
    check_paths(instance, fast)


@SETTINGS
@given(data=map_instances(max_tasks=5))
def test_fast_f_equals_brute_force_on_grid_maps(data: dict) -> None:
    _fast_equals_brute_on_grid(data)


@SETTINGS
@given(kwargs=float_maps())
def test_fast_f_equals_brute_force_on_float_maps(kwargs: dict) -> None:
    _fast_equals_brute_on_floats(kwargs)


@pytest.mark.slow
@SLOW
@given(data=map_instances(max_tasks=6))
def test_fast_f_equals_brute_force_on_grid_maps_long(data: dict) -> None:
    _fast_equals_brute_on_grid(data)


@pytest.mark.slow
@SLOW
@given(kwargs=float_maps(max_obstacles=8))
def test_fast_f_equals_brute_force_on_float_maps_long(kwargs: dict) -> None:
    _fast_equals_brute_on_floats(kwargs)


def _fast_equals_brute_on_grid_with_radius(data: dict) -> None:
    # Touching and overlapping grid obstacles with a robot radius: fans merge and pinch.
    radius = data["robot_radius"]
    points = [data["start"], *data["tasks"], data["end"]]
    instance, free = settle_instance(points, data["obstacles"], data.get("boundary"), radius)
    terminals = np.asarray(instance.terminals, dtype=float)
    fast = terminal_distances(free, terminals)
    assert_same_f(fast.distances, brute_force_f(free, terminals))
    check_paths(instance, fast)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=map_instances(max_tasks=4, radii=(0.25, 0.5)))
def test_fast_f_equals_brute_force_on_grid_maps_with_radius(data: dict) -> None:
    _fast_equals_brute_on_grid_with_radius(data)


@pytest.mark.slow
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=map_instances(max_tasks=5, radii=(0.1, 0.25, 0.5, 1.0)))
def test_fast_f_equals_brute_force_on_grid_maps_with_radius_long(data: dict) -> None:
    _fast_equals_brute_on_grid_with_radius(data)


@SETTINGS
@given(kwargs=float_maps(), data=st.data())
def test_f_is_a_metric(kwargs: dict, data: st.DataObject) -> None:
    instance, free = settle_instance(**kwargs)
    f = terminal_distances(free, np.asarray(instance.terminals)).distances
    assert np.array_equal(f, f.T)
    assert np.all(np.diag(f) == 0)
    finite = np.where(np.isfinite(f), f, 1e300)
    # f[i, j] <= f[i, k] + f[k, j] for all i, j, k (infinite entries excluded by the cap).
    through = (finite[:, :, None] + finite[None, :, :]).min(axis=1)
    assert np.all(finite <= through * (1 + 1e-12) + 1e-12)


@SETTINGS
@given(
    kwargs=float_maps(),
    factor=st.sampled_from([1e-3, 1e4, 1.0, 1000.0]),
    offset=st.sampled_from([(0.0, 0.0), (1e5, -2e5), (-3e6, 4e6)]),
)
def test_scaling_the_map_scales_f(kwargs: dict, factor: float, offset: tuple) -> None:
    instance, free = settle_instance(**kwargs)
    f = terminal_distances(free, np.asarray(instance.terminals)).distances
    # The offset is in the map's units (a site plan in UTM coordinates): about 1e5 to 1e6 times
    # the map's size, which leaves some 1e-10 of relative precision.
    moved = scaled(instance, factor, (offset[0] * factor, offset[1] * factor))
    g = terminal_distances(build_free_space(moved), np.asarray(moved.terminals)).distances
    assert_same_f(g, f * factor, rel=1e-7 if offset != (0.0, 0.0) else 1e-9)


@pytest.mark.parametrize("kind", ["convex", "nonconvex", "warehouse"])
@pytest.mark.parametrize("radius", [0.0, 0.2])
def test_fast_f_equals_brute_force_on_generated_fields(kind: str, radius: float) -> None:
    instance = generate_instance(12, 6, seed=3, robot_radius=radius, kind=kind)
    free = build_free_space(instance)
    terminals = np.asarray(instance.terminals, dtype=float)
    fast = terminal_distances(free, terminals)
    assert_same_f(fast.distances, brute_force_f(free, terminals))
    check_paths(instance, fast)
