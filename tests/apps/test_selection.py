"""The candidates of the end-of-training selection: which evaluated models are kept."""

from __future__ import annotations

import json

from swarmkit.apps.selection import Candidates


def _metrics(steps: int, success: float, fraction: float = 0.5) -> dict:
    return {"timesteps": steps, "success_rate": success, "track_fraction": fraction}


def _offer(cands: Candidates, steps: int, success: float, fraction: float = 0.5) -> bool:
    def save(folder):
        (folder / "model.zip").write_bytes(b"model %d" % steps)

    return cands.offer(_metrics(steps, success, fraction), save)


def test_only_the_best_few_evaluations_are_kept(tmp_path):
    cands = Candidates(tmp_path, keep=2)
    assert _offer(cands, 1000, 0.50)
    assert _offer(cands, 2000, 0.25)  # fewer than two kept yet
    assert _offer(cands, 3000, 0.75)  # replaces the 0.25 one
    assert not _offer(cands, 4000, 0.40)  # below both
    assert _offer(cands, 5000, 0.50, fraction=0.9)  # ties 0.50 on success, flies further
    kept = cands.all()
    assert [c.timesteps for c in kept] == [3000, 5000]
    assert sorted(p.name for p in (tmp_path / "candidates").iterdir()) == [
        "000000003000",
        "000000005000",
    ]
    assert (kept[0].path / "model.zip").read_bytes() == b"model 3000"
    assert json.loads((kept[1].path / "metrics.json").read_text())["track_fraction"] == 0.9


def test_a_later_model_wins_an_exact_tie(tmp_path):
    cands = Candidates(tmp_path, keep=1)
    assert _offer(cands, 1000, 0.5)
    assert _offer(cands, 2000, 0.5)
    assert [c.timesteps for c in cands.all()] == [2000]


def test_keep_zero_saves_nothing(tmp_path):
    cands = Candidates(tmp_path, keep=0)
    assert not _offer(cands, 1000, 1.0)
    assert not (tmp_path / "candidates").exists() and cands.all() == []


def test_a_new_instance_reads_the_folder(tmp_path):
    _offer(Candidates(tmp_path, keep=3), 1000, 0.3)
    _offer(Candidates(tmp_path, keep=3), 2000, 0.6)
    assert [c.timesteps for c in Candidates(tmp_path, keep=3).all()] == [2000, 1000]


def test_a_second_model_at_the_same_step_count_gets_its_own_folder(tmp_path):
    # A resumed run evaluates again at step counts its first launch reached.
    cands = Candidates(tmp_path, keep=3)
    assert _offer(cands, 3000, 0.9)
    assert _offer(cands, 3000, 0.5)
    kept = cands.all()
    assert [(c.timesteps, c.metrics["success_rate"]) for c in kept] == [(3000, 0.9), (3000, 0.5)]
    assert sorted(c.path.name for c in kept) == ["000000003000", "000000003000-1"]
    assert (kept[0].path / "model.zip").read_bytes() == b"model 3000"
