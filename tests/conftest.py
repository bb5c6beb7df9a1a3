"""Fixtures shared across test folders."""

import pytest


@pytest.fixture
def one_torch_thread():
    """Run torch on one thread for the test (PPO and rollouts are faster and deterministic)."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
