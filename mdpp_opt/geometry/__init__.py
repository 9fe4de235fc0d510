"""Geometry: from an instance's polygons to the terminal distance matrix F.

The stages, one module each, in the order the data flows:

1. :mod:`~mdpp_opt.geometry.freespace`: obstacles merged and inflated by the robot's radius,
   the boundary shrunk, the terminals checked; the free region with its reflex corners;
2. :mod:`~mdpp_opt.geometry.visibility`: the reduced visibility graph over those corners and
   the terminals (the paper's matrix E, restricted to segments a shortest path can use);
3. :mod:`~mdpp_opt.geometry.distances`: Dijkstra from the terminals, giving F and the paths
   behind it (:class:`~mdpp_opt.geometry.distances.DistanceMatrix`).

Beside them, :mod:`~mdpp_opt.geometry.reference` tests every pair with shapely (the brute-force
check of the visibility graph) and :mod:`~mdpp_opt.geometry.all_nodes` builds the paper's own
``n x n`` matrices over every obstacle vertex. These modules know shapely, numpy and scipy and
nothing about ordering, files or the terminal.

Nothing is imported here, so importing one stage (say ``freespace``, which needs no scipy)
loads only what that stage needs; import from the modules themselves.
"""
