"""Merging collected datasets (LeRobot's aggregate_datasets behind `harvest-bt merge-datasets`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from harvest_bt.cli import main
from harvest_bt.learning.collection.merge import MERGE_FILE, merge_datasets

from tiny_lerobot import REPO, make_dataset


def load(root):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(REPO, root=root)


def test_merged_dataset_holds_every_episode_in_order(tmp_path):
    a = make_dataset(tmp_path / "a", episodes=2, frames=12, seed=1)
    b = make_dataset(tmp_path / "b", episodes=3, frames=10, seed=2)
    (b / "collect_config.json").write_text(json.dumps({"seed": 2, "learner": "x"}))
    report = merge_datasets([a, b], tmp_path / "ab", repo_id=REPO)
    assert (report.episodes, report.frames) == (5, 2 * 12 + 3 * 10)
    merged, da, db = load(tmp_path / "ab"), load(a), load(b)
    assert merged.num_episodes == 5 and merged.num_frames == 54
    key = "observation.environment_state"
    cols = merged.hf_dataset.with_format("numpy")
    assert np.array_equal(np.asarray(cols["episode_index"]), np.repeat([0, 1, 2, 3, 4], [12, 12, 10, 10, 10]))
    assert np.allclose(merged[0][key], da[0][key]) and np.allclose(merged[24][key], db[0][key])
    assert np.allclose(merged[53][key], db[29][key])
    info = json.loads((tmp_path / "ab" / MERGE_FILE).read_text())
    assert [s["episodes"] for s in info["sources"]] == [2, 3]
    assert info["sources"][0]["collect_config"] is None and info["sources"][1]["collect_config"]["learner"] == "x"
    assert "merged" in str(report) and "5 episodes" in str(report)


def test_merge_refuses_mismatched_or_missing_datasets_in_one_line(tmp_path):
    a = make_dataset(tmp_path / "a", episodes=1, frames=5, seed=1)
    m = make_dataset(tmp_path / "m", episodes=1, frames=5, seed=1, masks=True)
    small = make_dataset(tmp_path / "s", episodes=1, frames=5, seed=1, shape=(24, 32))
    with pytest.raises(ValueError, match=r"different features \(observation.images.masks in only one\)"):
        merge_datasets([a, m], tmp_path / "out", repo_id=REPO)
    with pytest.raises(ValueError, match=r"feature 'observation.images.wrist' is \('image', \(24, 32, 3\)\)"):
        merge_datasets([a, small], tmp_path / "out", repo_id=REPO)
    with pytest.raises(FileNotFoundError, match="no LeRobotDataset"):
        merge_datasets([a, tmp_path / "nothing"], tmp_path / "out", repo_id=REPO)
    with pytest.raises(FileExistsError, match="new directory"):
        merge_datasets([a, m], m, repo_id=REPO)
    with pytest.raises(ValueError, match="twice"):
        merge_datasets([a, a], tmp_path / "out", repo_id=REPO)
    assert not (tmp_path / "out").exists()


def test_merge_datasets_command(tmp_path, capsys):
    a = make_dataset(tmp_path / "a", episodes=1, frames=5, seed=1)
    m = make_dataset(tmp_path / "m", episodes=1, frames=5, seed=1, masks=True)
    capsys.readouterr()  # what making the datasets printed
    assert main(["merge-datasets", str(a), str(m), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("harvest-bt: error:") and "masks" in err[0]



def test_a_merged_dataset_merges_again(tmp_path):
    # collections write one episode-metadata file per finalize/resume session; LeRobot packs them
    # into one file but offsets their file index as if not (harvest_bt.learning.collection.merge)
    a = make_dataset(tmp_path / "a", episodes=3, frames=6, seed=1, sessions=3)
    b = make_dataset(tmp_path / "b", episodes=2, frames=5, seed=2, sessions=2)
    c = make_dataset(tmp_path / "c", episodes=1, frames=4, seed=3)
    assert len(list((a / "meta" / "episodes").rglob("*.parquet"))) == 3
    merge_datasets([a, b], tmp_path / "ab", repo_id=REPO)
    report = merge_datasets([tmp_path / "ab", c], tmp_path / "abc", repo_id=REPO)
    assert (report.episodes, report.frames) == (6, 3 * 6 + 2 * 5 + 4)
    merged, dc = load(tmp_path / "abc"), load(c)
    cols = merged.hf_dataset.with_format("numpy")
    assert np.array_equal(np.asarray(cols["episode_index"]), np.repeat(np.arange(6), [6, 6, 6, 5, 5, 4]))
    key = "observation.environment_state"
    assert np.allclose(merged[merged.num_frames - 1][key], dc[3][key])


def test_a_merge_with_lerobots_stale_index_is_refused_in_one_line(tmp_path):
    from lerobot.datasets.aggregate import aggregate_datasets

    a = make_dataset(tmp_path / "a", episodes=2, frames=5, seed=1, sessions=2)
    b = make_dataset(tmp_path / "b", episodes=2, frames=5, seed=2, sessions=2)
    aggregate_datasets(repo_ids=[REPO, REPO], aggr_repo_id=REPO, roots=[a, b], aggr_root=tmp_path / "stale")
    with pytest.raises(ValueError, match=r"stale: its episode metadata names meta/episodes/chunk-000/file-00\d"
                                         r".parquet, which it does not have .* merge its sources instead") as err:
        merge_datasets([tmp_path / "stale", a], tmp_path / "out", repo_id=REPO)
    assert "\n" not in str(err.value) and not (tmp_path / "out").exists()
