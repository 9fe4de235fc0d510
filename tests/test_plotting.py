"""Figures: what is drawn, how labels scale with the number of tasks, and the files written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mdpp_opt import load_instance, solve
from mdpp_opt.generate import generate_instance
from mdpp_opt.plan import Plan
from mdpp_opt.plotting import MARGIN_GID, PATH_GID, plot_instance, save_figure

INSTANCES = Path(__file__).resolve().parents[1] / "instances"


def texts(fig) -> list[str]:
    (ax,) = [a for a in fig.axes if a.get_title()]
    return [t.get_text() for t in ax.texts if t.get_text()]


def straight_plan(instance, order) -> Plan:
    """A plan that joins the stops by straight lines: enough to exercise the drawing."""
    stops = [instance.start, *(instance.tasks[i].xy for i in order), instance.end]
    return Plan(instance.name, "routing", "feasible", 1.0, None, tuple(order), tuple(stops), ())


def test_small_plan_numbers_tasks_by_visiting_order():
    instance = load_instance(INSTANCES / "paper.json")
    plan = solve(instance)
    fig = plot_instance(instance, plan)
    assert sorted(texts(fig)) == ["1", "2", "3"]
    (ax,) = [a for a in fig.axes if a.get_title()]
    title = ax.get_title()
    assert "paper-like" in title and f"{plan.length:.6g}" in title and plan.solver in title
    (route,) = [line for line in ax.lines if line.get_gid() == PATH_GID]
    np.testing.assert_array_equal(route.get_xydata(), np.asarray(plan.path))
    # Task "1" is drawn on the first task visited.
    (first,) = [t for t in ax.texts if t.get_text() == "1"]
    assert tuple(first.xy) == instance.tasks[plan.order[0]].xy


def test_without_plan_tasks_show_their_ids_and_no_path_is_drawn():
    instance = load_instance(INSTANCES / "paper.json")
    fig = plot_instance(instance)
    assert sorted(texts(fig)) == ["T1", "T2", "T3"]
    (ax,) = [a for a in fig.axes if a.get_title()]
    assert not [line for line in ax.lines if line.get_gid() == PATH_GID]
    assert ax.get_title() == "paper-like: 3 tasks"


def test_large_plan_labels_only_every_nth_task_and_colours_the_order():
    instance = generate_instance(5, 1000, seed=2)
    order = list(range(1000))
    fig = plot_instance(instance, straight_plan(instance, order))
    labels = texts(fig)
    assert 10 <= len(labels) <= 25
    assert all(int(label) % 50 == 0 for label in labels)
    assert any(
        a.get_label() == "<colorbar>" or "visiting order" in a.get_xlabel() for a in fig.axes
    )


def test_large_instance_without_plan_has_no_labels():
    instance = generate_instance(5, 500, seed=2)
    assert texts(plot_instance(instance)) == []


def test_robot_radius_margin_is_shaded():
    instance = load_instance(INSTANCES / "maze.json")
    (ax,) = [a for a in plot_instance(instance).axes if a.get_title()]
    assert [p for p in ax.patches if p.get_gid() == MARGIN_GID]
    legend = [t.get_text() for t in ax.figure.legends[0].get_texts()]
    assert "robot radius 0.5 margin" in legend
    plain = load_instance(INSTANCES / "paper.json")
    (ax,) = [a for a in plot_instance(plain).axes if a.get_title()]
    assert not [p for p in ax.patches if p.get_gid() == MARGIN_GID]


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_save_figure_writes_the_format_of_the_extension(tmp_path, suffix):
    instance = load_instance(INSTANCES / "warehouse.json")
    plan = straight_plan(instance, list(range(len(instance.tasks))))
    out = tmp_path / f"fig{suffix}"
    save_figure(instance, plan, out)
    data = out.read_bytes()
    if suffix == ".png":
        assert data.startswith(b"\x89PNG")
    else:
        assert f'id="{PATH_GID}"'.encode() in data and b"<svg" in data


def test_svg_output_is_reproducible(tmp_path):
    instance = load_instance(INSTANCES / "paper.json")
    save_figure(instance, None, tmp_path / "a.svg")
    save_figure(instance, None, tmp_path / "b.svg")
    assert (tmp_path / "a.svg").read_bytes() == (tmp_path / "b.svg").read_bytes()


def test_unknown_figure_format():
    instance = load_instance(INSTANCES / "paper.json")
    with pytest.raises(ValueError, match="figure format"):
        save_figure(instance, None, "fig.jpg")
