"""Heuristic control-point search (thesis §5.2): the greedy parallel-prior adjustor."""
