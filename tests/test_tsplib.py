"""TSPLIB reader, metric rounding, and published optima reproduced end to end."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance
from mdpp_opt.ordering import OPTIMAL, Problem, Stop, get_solver
from mdpp_opt.ordering.metric import metric_cost
from mdpp_opt.readers.tsplib import read_optima, read_tsplib

TSPLIB = Path(__file__).resolve().parents[2] / "shared" / "tsplib"
BAD = Path(__file__).parent / "data" / "tsplib"


def published_optima() -> dict[str, int]:
    return read_optima((TSPLIB / "solutions").read_text())


def ordering_cost(instance: Instance) -> np.ndarray:
    """F for an obstacle-free instance: straight-line distances between the terminals."""
    points = np.array(instance.terminals)
    distances = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    return metric_cost(distances, instance.metric)


needs_tsplib = pytest.mark.skipif(not TSPLIB.is_dir(), reason="shared/tsplib not present")


@needs_tsplib
@pytest.mark.parametrize("name", ["berlin52", "eil51", "st70"])
def test_published_optimum_reproduced(name: str) -> None:
    instance = read_tsplib((TSPLIB / f"{name}.tsp").read_text(), name)
    cost = ordering_cost(instance)
    result = get_solver("cp-sat")(Problem.single(cost, 0, cost.shape[0] - 1), Stop.within(120))
    assert result.status == OPTIMAL
    assert result.length == published_optima()[name]


@needs_tsplib
def test_reader_shape_of_berlin52() -> None:
    instance = read_tsplib((TSPLIB / "berlin52.tsp").read_text(), "fallback")
    assert instance.name == "berlin52"
    assert instance.metric == "EUC_2D"
    assert instance.closed and instance.start == (565.0, 575.0)
    assert len(instance.tasks) == 51
    assert instance.tasks[0].id == "2" and instance.tasks[0].xy == (25.0, 185.0)
    assert instance.tasks[-1].id == "52"


def test_ceil_2d_and_default_name() -> None:
    text = "TYPE : TSP\nDIMENSION : 3\nEDGE_WEIGHT_TYPE : CEIL_2D\nNODE_COORD_SECTION\n"
    text += "1 0 0\n3 3 4\n2 0.5 0\nEOF\n"
    instance = read_tsplib(text, "tiny")
    assert instance.name == "tiny" and instance.metric == "CEIL_2D"
    assert [t.id for t in instance.tasks] == ["2", "3"]
    cost = ordering_cost(instance)
    assert cost[0, 1] == 1.0  # ceil(0.5)
    assert cost[0, 2] == 5.0  # exactly 5, not pushed up to 6 by float noise


def test_fixed_edge_is_a_path_between_its_ends() -> None:
    text = "NAME: hp\nTYPE: TSP\nDIMENSION: 4\nEDGE_WEIGHT_TYPE: EUC_2D\n"
    text += "FIXED_EDGES_SECTION\n1 3\n-1\nNODE_COORD_SECTION\n1 0 0\n2 1 0\n3 2 0\n4 3 0\nEOF\n"
    instance = read_tsplib(text, "hp")
    assert instance.start == (0.0, 0.0) and instance.end == (2.0, 0.0)
    assert [t.id for t in instance.tasks] == ["2", "4"]


def test_euc_2d_rounds_to_nearest() -> None:
    d = np.array([0.49, 0.5, 1.5, 2.4999])
    assert metric_cost(d, "EUC_2D").tolist() == [0.0, 1.0, 2.0, 2.0]
    assert metric_cost(d, "CEIL_2D").tolist() == [1.0, 1.0, 2.0, 3.0]
    assert metric_cost(d, "euclidean").tolist() == d.tolist()


@pytest.mark.parametrize(
    ("file", "message"),
    [
        ("unsupported_metric.tsp", r"^unsupported EDGE_WEIGHT_TYPE GEO \(supported: EUC_2D"),
        ("explicit_weights.tsp", r"^unsupported EDGE_WEIGHT_TYPE EXPLICIT"),
        ("unsupported_type.tsp", r"^unsupported TSPLIB TYPE ATSP"),
        ("truncated.tsp", r"^NODE_COORD_SECTION has 4 of 5 nodes$"),
        ("missing_dimension.tsp", r"^TSPLIB file has no DIMENSION$"),
        ("missing_coords.tsp", r"^TSPLIB file has no NODE_COORD_SECTION$"),
        ("bad_coordinate.tsp", r"^NODE_COORD_SECTION line 7: bad coordinate 'one'$"),
        ("malformed_line.tsp", r"^NODE_COORD_SECTION line 7: expected 'node x y', got '2 1'$"),
        ("duplicate_node.tsp", r"^NODE_COORD_SECTION line 8: node 2 given twice$"),
        ("node_out_of_range.tsp", r"^NODE_COORD_SECTION line 8: node 4 outside 1\.\.3$"),
    ],
)
def test_bad_file_is_refused(file: str, message: str) -> None:
    with pytest.raises(InstanceError, match=message) as caught:
        read_tsplib((BAD / file).read_text(), "bad")
    assert "\n" not in str(caught.value)
