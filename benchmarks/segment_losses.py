"""Where episodes of random tracks are lost, read from ``eval.json`` files.

``python benchmarks/segment_losses.py <eval.json> [<eval.json> ...] [--case columns]``
reads the episodes of one case (each file's, or the file itself when it holds a single
evaluation) and prints, over all files together:

- tracks flown, by their number of waypoints;
- segments lost, of those entered, by segment. Segment k is the flight to waypoint k;
  an episode enters every segment up to the one its hindmost agent flew when it ended,
  and a failed one loses that segment;
- segments lost by the bearing of the segment's waypoint normal from the swarm's start
  heading (``start_yaw``), in 30 deg bins: how far a segment turns away from the way
  the agents faced at the start.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from pathlib import Path


def episodes_of(path: Path, case: str) -> list[dict]:
    report = json.loads(path.read_text())
    if "cases" in report:
        if case not in report["cases"]:
            raise SystemExit(f"{path}: no case {case!r}; it holds {sorted(report['cases'])}")
        report = report["cases"][case]
    if "episodes" not in report:
        raise SystemExit(f"{path}: no per-episode records ('episodes')")
    return report["episodes"]


def bearing(normal: list[float], yaw: float) -> float:
    """|angle| (deg) between a waypoint's normal and the heading ``yaw`` (rad)."""
    turn = math.atan2(normal[1], normal[0]) - yaw
    return abs(math.degrees(math.atan2(math.sin(turn), math.cos(turn))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--case", default="columns")
    args = parser.parse_args()
    flown, tracks = Counter(), Counter()
    entered, lost = Counter(), Counter()
    entered_by_angle, lost_by_angle = Counter(), Counter()
    for path in args.files:
        for e in episodes_of(path, args.case):
            waypoints = e["track"]["waypoints"]
            n, ok = len(waypoints), e["end_reason"] == "success"
            tracks[n] += 1
            flown[n] += ok
            last = n - 1 if ok else min(min(e["waypoints_passed"]), n - 1)
            for s in range(last + 1):
                b = min(int(bearing(waypoints[s]["normal"], e["track"]["start_yaw"]) // 30), 5)
                entered[s] += 1
                entered_by_angle[b] += 1
                if not ok and s == last:
                    lost[s] += 1
                    lost_by_angle[b] += 1
    print(f"{len(args.files)} file(s), case {args.case}, {sum(tracks.values())} episodes")
    print("tracks flown:", " / ".join(f"{n} wp {flown[n]} of {tracks[n]}" for n in sorted(tracks)))
    per_segment = (f"{k + 1}: {lost[k]} of {entered[k]}" for k in sorted(entered))
    print("segments lost:", " / ".join(per_segment))
    print("by bearing from the start heading:")
    for b in sorted(entered_by_angle):
        share = lost_by_angle[b] / entered_by_angle[b]
        print(
            f"  {30 * b:3d} to {30 * b + 30:3d} deg: {lost_by_angle[b]} of "
            f"{entered_by_angle[b]} lost ({100 * share:.1f}%)"
        )


if __name__ == "__main__":
    main()
