"""The ROS 2 message definitions a route bag uses, in the form MCAP's ``ros2msg`` schemas take.

A ``ros2msg`` schema is the type's own ``.msg`` text followed by every type it uses, each after a
line of 80 ``=`` and ``MSG: package/Type`` (the layout ``ros2 bag record`` writes and Foxglove
reads). The texts are those of ROS 2 Humble to Rolling (``std_msgs``, ``builtin_interfaces``,
``geometry_msgs``, ``nav_msgs``; unchanged across these releases), comments left out.
"""

from __future__ import annotations

_SEPARATOR = "=" * 80

_DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose",
    "geometry_msgs/PoseArray": "std_msgs/Header header\ngeometry_msgs/Pose[] poses",
    "nav_msgs/Path": "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses",
    "nav_msgs/MapMetaData": (
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\n"
        "uint32 height\ngeometry_msgs/Pose origin"
    ),
    "nav_msgs/OccupancyGrid": "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data",
}

_USES: dict[str, tuple[str, ...]] = {
    "std_msgs/Header": ("builtin_interfaces/Time",),
    "geometry_msgs/Pose": ("geometry_msgs/Point", "geometry_msgs/Quaternion"),
    "geometry_msgs/PoseStamped": ("std_msgs/Header", "geometry_msgs/Pose"),
    "geometry_msgs/PoseArray": ("std_msgs/Header", "geometry_msgs/Pose"),
    "nav_msgs/Path": ("std_msgs/Header", "geometry_msgs/PoseStamped"),
    "nav_msgs/MapMetaData": ("builtin_interfaces/Time", "geometry_msgs/Pose"),
    "nav_msgs/OccupancyGrid": ("std_msgs/Header", "nav_msgs/MapMetaData"),
}

PATH = "nav_msgs/msg/Path"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"


def schema_text(datatype: str) -> str:
    """The ``ros2msg`` schema of ``datatype`` (``nav_msgs/msg/Path``): its definition, then
    every type it depends on, each once, depth first."""
    package, _, name = datatype.split("/")
    root = f"{package}/{name}"
    order: list[str] = []

    def visit(kind: str) -> None:
        for used in _USES.get(kind, ()):
            if used not in order:
                order.append(used)
                visit(used)

    visit(root)
    parts = [_DEFINITIONS[root]]
    parts.extend(f"{_SEPARATOR}\nMSG: {kind}\n{_DEFINITIONS[kind]}" for kind in order)
    return "\n".join(parts) + "\n"
