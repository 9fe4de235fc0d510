"""The sparse path for long task lists: the problem over a sparse F, its routing, the greedy
start and the sparse lower bound."""
