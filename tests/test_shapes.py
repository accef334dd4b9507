"""``broadcast_shape`` against its oracle, ``torch.broadcast_shapes``: the same shape, or the same refusal."""

from __future__ import annotations

import pytest
import torch

from epfv2_zoo.geometry.shapes import broadcast_shape

CASES = [((), ()), ((3,), ()), ((1,), (4,)), ((2, 1, 3), (4, 1)), ((80, 128), (1, 4, 80, 128)),
         ((4, 80, 128), (1, 4, 80, 128)), ((5, 1, 1), (1, 6, 1), (1, 1, 7)), ((0,), (1,)), ((2, 0), (1, 0))]
BAD = [((2,), (3,)), ((4, 80, 128), (2, 80, 128)), ((2, 3), (3, 3), (1,)), ((0,), (2,))]


@pytest.mark.parametrize("shapes", CASES)
def test_broadcast_shape_equals_torch(shapes):
    assert broadcast_shape(*shapes) == tuple(torch.broadcast_shapes(*shapes))


@pytest.mark.parametrize("shapes", BAD)
def test_broadcast_shape_refuses_what_torch_refuses(shapes):
    with pytest.raises(RuntimeError):
        torch.broadcast_shapes(*shapes)
    with pytest.raises(RuntimeError, match="do not broadcast"):
        broadcast_shape(*shapes)
