"""Exact ordering solvers: enumeration, Held-Karp, CP-SAT and the circuit model they share."""
