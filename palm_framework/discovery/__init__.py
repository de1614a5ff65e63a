"""PALM's Phases 1 and 2: learn a hierarchy from demonstrations, and turn task graphs into
hierarchies of L-AMDPs (see docs/hierarchy-learning.md and docs/demonstrations.md)."""
