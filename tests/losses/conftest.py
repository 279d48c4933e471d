"""Fixtures of the loss tests: the model tests' (one torch thread)."""

from tests.models.conftest import one_torch_thread

__all__ = ["one_torch_thread"]
