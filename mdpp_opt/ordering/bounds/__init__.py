"""Lower bounds on a dense F (Held-Karp 1-tree)."""
