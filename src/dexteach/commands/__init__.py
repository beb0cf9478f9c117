"""CLI command dataclasses, one module per area (sim, train, demos, ...)."""
