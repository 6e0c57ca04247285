"""The heading frame's pass over the blocks a sensor declares."""

from __future__ import annotations

import numpy as np
import pytest

from swarmkit.core.sensor import Component
from swarmkit.sensors.base import ObservationFrame

BLOCKS = (
    Component("rotation", 9, "body->world", "-"),
    Component("points", 4, "world", "m", vector=2),  # two planar points
    Component("position", 3, "world", "m"),  # absolute: no vector to turn
    Component("ranges", 2, "-", "m"),
)


def test_a_plugin_block_is_turned_by_the_vector_size_it_declares():
    frame = ObservationFrame(BLOCKS, "heading")
    out = np.zeros((1, 1, 18), dtype=np.float32)
    # Yawed 90 deg: the body's x axis is the world's y axis (R row-major).
    out[0, 0, 0:9] = [0, -1, 0, 1, 0, 0, 0, 0, 1]
    out[0, 0, 9:13] = [1, 0, 0, 2]  # world (1, 0) and (0, 2)
    out[0, 0, 13:18] = [5, 6, 7, 0.5, 0.25]
    frame.apply(out)
    # (1, 0) lies to the body's right, (0, 2) ahead of it; the rest is kept.
    np.testing.assert_allclose(out[0, 0, 9:13], [0, -1, 2, 0], atol=1e-6)
    np.testing.assert_allclose(out[0, 0, 13:18], [5, 6, 7, 0.5, 0.25])
    np.testing.assert_allclose(out[0, 0, 0:9], [1, 0, 0, 0, 1, 0, 0, 0, 1], atol=1e-6)
    assert [c.frame for c in frame.components] == ["body->heading", "heading", "world", "-"]


def test_the_world_frame_keeps_every_block_and_its_label():
    frame = ObservationFrame(BLOCKS, "world")
    out = np.arange(18, dtype=np.float32).reshape(1, 1, 18)
    frame.apply(out)
    np.testing.assert_array_equal(out.ravel(), np.arange(18))
    assert frame.components == BLOCKS


def test_a_block_of_broken_vectors_is_refused_with_its_name():
    broken = (BLOCKS[0], Component("points", 5, "world", "m", vector=2))
    with pytest.raises(ValueError, match=r"'points': vectors of 2 entries in 5 entries"):
        ObservationFrame(broken, "heading")
    with pytest.raises(ValueError, match="reads the yaw from a 'rotation' block"):
        ObservationFrame(BLOCKS[1:], "heading")
