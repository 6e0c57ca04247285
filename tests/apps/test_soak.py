"""``benchmarks/soak.py`` steps the LiDAR env and reports its memory in parseable lines."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "soak.py"
REPORT = re.compile(r"t=(\d+) s rss=([\d.]+) MB agent_steps=(\d+) episodes=(\d+) rate=(\d+)$")
SUMMARY = re.compile(
    r"growth=([+-][\d.]+) % first=([\d.]+) MB last=([\d.]+) MB max=([\d.]+) MB reports=(\d+)$"
)


def test_a_short_soak_reports_memory_every_interval():
    # 6 s with a report every second and a full reset every 50 steps, 8 worlds x 4 agents.
    run = subprocess.run(
        [sys.executable, str(SCRIPT), "--minutes", "0.1", "--interval", "1", "--worlds", "8"]
        + ["--reset-every", "50", "--max-growth", "1000"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.strip().splitlines()
    reports = [REPORT.match(line) for line in lines[:-1]]
    assert all(reports) and len(reports) >= 4, run.stdout
    t, rss, steps, episodes = (
        [float(m.group(k)) for m in reports]
        for k in (1, 2, 3, 4)  # type: ignore[union-attr]
    )
    assert t == sorted(t) and t[-1] <= 7
    assert all(50 < r < 50_000 for r in rss)  # MB: a Python process with NumPy and torch
    assert steps == sorted(steps) and steps[0] > 0 and all(s % 32 == 0 for s in steps)
    assert episodes[-1] > 0  # the flailing half of the worlds crashes and resets
    summary = SUMMARY.match(lines[-1])
    assert summary, lines[-1]
    growth, first, last, peak, count = (float(summary.group(k)) for k in range(1, 6))
    assert (first, last, peak, count) == (rss[0], rss[-1], max(rss), len(rss))
    assert abs(growth - 100 * (last - first) / first) < 0.02


def test_growth_beyond_the_limit_fails_the_run(capsys):
    # In this process (its kernels are warm): a limit below any growth the run can show
    # (-100%: the RSS would have to vanish) fails it with exit code 1.
    import importlib.util

    spec = importlib.util.spec_from_file_location("soak", SCRIPT)
    assert spec is not None and spec.loader is not None
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    args = ["--minutes", "0.05", "--interval", "1", "--worlds", "2", "--max-growth", "-100"]
    assert soak.main(args) == 1
    assert SUMMARY.match(capsys.readouterr().out.strip().splitlines()[-1])
    assert soak.main([*args[:-1], "1000"]) == 0
