"""Adapters from the batched tasks to other env APIs (Gymnasium)."""
