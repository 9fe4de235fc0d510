"""``mdpp map``: the obstacles of a ROS map_server map, with the extraction's statistics."""

from __future__ import annotations

import argparse
from pathlib import Path

from mdpp_opt.cli.common import (
    EXIT_OK,
    UsageError,
    announce,
    check_output,
    radius_value,
    same_file,
    verbosity_arguments,
    write_outputs,
)

MAP_FORMATS = (".geojson", ".json")


def add_command(commands: argparse._SubParsersAction) -> None:
    """``mdpp map``'s sub-parser."""
    grid_map = commands.add_parser(
        "map",
        help="extract the obstacles of a ROS map_server map",
        description=(
            "Turn an occupancy grid (map_server YAML and its PGM or PNG image) into obstacle "
            "polygons along the cell edges, simplified conservatively (the obstacles still "
            "contain every blocked cell), and print the extraction's statistics. Occupied and "
            "unknown cells and everything outside the image are blocked; with a robot radius "
            "the obstacles are those of the robot's configuration space."
        ),
        epilog="example: mdpp map instances/maps/turtlebot3_world/map.yaml -o map.geojson",
    )
    grid_map.add_argument("map", metavar="MAP.yaml", help="map_server YAML file")
    grid_map.add_argument(
        "-o", "--output", metavar="FILE", help="write the obstacles (.geojson or .json)"
    )
    grid_map.add_argument(
        "--robot-radius",
        type=radius_value,
        default=0.0,
        metavar="R",
        help="robot radius (default 0)",
    )
    grid_map.add_argument("--unknown-free", action="store_true", help="count unknown cells as free")
    verbosity_arguments(grid_map)
    grid_map.set_defaults(run=run_map)


def run_map(args: argparse.Namespace) -> int:
    from mdpp_opt.geometry.grid import grid_free_space
    from mdpp_opt.readers.rosmap import read_map

    check_output(args.output, MAP_FORMATS, "obstacle file")
    grid = read_map(Path(args.map), shown=args.map)
    if args.output and (same_file(args.output, args.map) or same_file(args.output, grid.image)):
        raise UsageError(f"obstacle file {args.output!r} is the map itself")
    announce(f"extracting obstacles of map {grid.name} ({grid.cells:,} cells)...")
    free = grid_free_space(grid, args.robot_radius, args.unknown_free)
    if args.output:
        from mdpp_opt.writers.map_obstacles import map_to_geojson, map_to_json

        writer = map_to_geojson if args.output.lower().endswith(".geojson") else map_to_json
        write_outputs([(args.output, writer(grid, free, args.robot_radius))])
    if not args.quiet:
        print(format_map_summary(grid, free, args.robot_radius))
    return EXIT_OK


def format_map_summary(grid: object, free: object, robot_radius: float) -> str:
    """What ``mdpp map`` prints: cells, outline and corners before and after simplification."""
    from mdpp_opt.geometry.grid import GridFreeSpace
    from mdpp_opt.occupancy import OccupancyGrid

    assert isinstance(grid, OccupancyGrid) and isinstance(free, GridFreeSpace)
    st = free.stats
    rows, cols = grid.shape
    parts = getattr(free.region, "geoms", [free.region])
    fewer = st.vertices_before / max(st.vertices_after, 1)
    return "\n".join(
        [
            f"map       {grid.name}  {cols} x {rows} cells of {grid.resolution:g} m "
            f"({st.free:,} free, {st.occupied:,} occupied, {st.unknown:,} unknown)",
            f"robot     radius {robot_radius:g} m: {st.blocked_for_robot:,} cells blocked for "
            f"it, {st.components:,} free components",
            f"outline   {len(parts):,} free polygons, {st.rings:,} rings",
            f"vertices  {st.vertices_before:,} along the cell edges ({st.reflex_before:,} "
            f"corners) -> {st.vertices_after:,} simplified ({st.reflex_after:,} corners), "
            f"{fewer:.1f}x fewer",
            f"time      {st.seconds:.3g} s",
        ]
    )
