"""The one record format of a planning run: resumable, sharded, and refusing to mix runs."""
import pytest

from nff_vision.planning.records import RunRecords, parse_shard


def test_shards_split_the_items_and_a_resumed_run_plans_only_what_has_no_file(tmp_path):
    rec = RunRecords(tmp_path / "run", items="tasks")
    items = ["00010:001", "00010:002", "00015:001", "00015:002", "00023:001"]
    assert rec.begin({"config": {"candidates": 10}}) is None  # a new run
    assert rec.pending(items, (0, 2)) == ["00010:001", "00015:001", "00023:001"]
    assert rec.pending(items, "1/2") == ["00010:002", "00015:002"]
    rec.write("00015:001", {"attempts": [1]})
    assert rec.path("00015:001") == tmp_path / "run" / "tasks" / "00015-001.json"
    assert rec.pending(items, (0, 2)) == ["00010:001", "00023:001"]  # killed and started again
    assert rec.read("00015:001", "attempts") == {"attempts": [1]}
    with pytest.raises(FileNotFoundError, match="4 of 5 items have no record yet"):
        rec.require(items)


def test_a_run_resumes_only_with_its_own_header_and_names_a_corrupt_record(tmp_path):
    rec = RunRecords(tmp_path, "run.json", suffix=".json")
    rec.begin({"config": {"candidates": 10}, "models": {"nff": "abc"}})
    assert rec.begin({"config": {"candidates": 10}, "models": {"nff": "abc"}}) == {
        "config": {"candidates": 10}, "models": {"nff": "abc"}}
    with pytest.raises(ValueError, match="run.json: it holds a run with other settings or models"):
        rec.begin({"config": {"candidates": 20}, "models": {"nff": "abc"}})

    def only_more_candidates(old, new):
        if new["config"]["candidates"] < old["config"]["candidates"]:
            raise ValueError("fewer candidates than before")

    rec.begin({"config": {"candidates": 20}}, only_more_candidates)  # a domain's own rule
    rec.path("t:1").write_text("{not json")
    with pytest.raises(ValueError, match="t-1.json is corrupt .*rerun the same command"):
        rec.read("t:1", "attempts")
    rec.path("t:2").write_text('{"other": 1}')
    with pytest.raises(ValueError, match="t-2.json is corrupt"):  # valid JSON without the record's field
        rec.read("t:2", "attempts")


@pytest.mark.parametrize("bad", ["2/2", "-1/2", "0/0", "a/b", "1"])
def test_a_bad_shard_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="--shard"):
        parse_shard(bad)
