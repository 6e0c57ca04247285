"""Every episode starts at the track's start positions."""

from __future__ import annotations

from dataclasses import dataclass

from swarmkit.core.registry import RESETS
from swarmkit.core.reset import ResetStrategy


@RESETS.register("start")
class Start(ResetStrategy):
    @dataclass
    class Params:
        pass
