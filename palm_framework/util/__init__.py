"""Small helpers shared across the package, each kept in one copy (one module, one job)."""
