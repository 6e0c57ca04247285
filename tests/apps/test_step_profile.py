"""``benchmarks/step_profile.py`` runs and accounts for the whole step."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "step_profile.py"


@pytest.mark.parametrize("frames", [1, 3])
def test_stages_add_up_to_the_step(frames):
    run = subprocess.run(
        [
            sys.executable, str(SCRIPT), "--sensor", "lidar", "--agents", "64", "--steps", "5",
            f"env.obs_frames={frames}",
        ],  # fmt: skip
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    lines = run.stdout.strip().splitlines()
    assert lines[0].startswith("sensor=lidar, 64 agents, 1 thread(s): ")
    total = float(re.search(r": ([\d.]+) ns/agent-step", lines[0]).group(1))
    stages = {
        m.group(1).strip(): float(m.group(2))
        for m in (re.match(r"  (.+?)\s+(-?[\d.]+) ns", line) for line in lines[1:])
        if m
    }
    assert {"dynamics", "sensor (incl. after resets)", "rewards", "NumPy glue"} <= set(stages)
    assert {"resets, besides the draws", "layout and track draws"} <= set(stages)
    # With a memory of frames, its two stages besides the ten of every step.
    history = {"observation history, push", "observation history, restarts"}
    assert (history <= set(stages)) == (frames > 1)
    assert len(stages) == (10 if frames == 1 else 12)
    # Rounding to 0.1 ns per stage is all that separates the sum from the total.
    assert abs(sum(stages.values()) - total) <= 1.0
