"""Sections of docs/RESULTS.md are rewritten between their markers, and nothing else is touched."""
import runpy

import pytest

from nff_vision.report import replace_section

from .paths import REPO


def test_replace_section_fills_an_empty_section_and_rewrites_a_full_one(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text("head\n<!-- a:begin -->\n<!-- a:end -->\nmiddle\n<!-- b:begin -->\nold\n<!-- b:end -->\ntail\n")
    replace_section(doc, "a", "new a\nrows")
    replace_section(doc, "b", "new b")
    assert doc.read_text() == ("head\n<!-- a:begin -->\nnew a\nrows\n<!-- a:end -->\nmiddle\n"
                               "<!-- b:begin -->\nnew b\n<!-- b:end -->\ntail\n")
    replace_section(doc, "a", "again")  # idempotent on its own output
    assert "<!-- a:begin -->\nagain\n<!-- a:end -->" in doc.read_text() and "new b" in doc.read_text()


def test_replace_section_names_missing_markers(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text("no markers\n")
    with pytest.raises(ValueError, match="no <!-- c:begin -->"):
        replace_section(doc, "c", "x")


def test_ablation_command_quotes_each_run_and_skips_empty_extras():
    from nff_vision.report import ablation_command, named_runs

    runs = ["shipped=models/nbody/nff.pt", "long run=runs/x/model.pt"]
    assert named_runs(runs) == [("shipped", "models/nbody/nff.pt"), ("long run", "runs/x/model.pt")]
    with pytest.raises(SystemExit, match="--run takes NAME=CKPT, got \\['models/nbody/nff.pt'\\]"):
        named_runs(["models/nbody/nff.pt"])
    with pytest.raises(SystemExit, match="--also takes CLASSIFIER=PLAN"):
        named_runs(["clf.pt="], "--also CLASSIFIER=PLAN")
    assert ablation_command("results/nbody_ablation.py", runs, "", "--section nbody-5000") == (
        'python scripts/results/nbody_ablation.py --run "shipped=models/nbody/nff.pt" --run "long run=runs/x/model.pt" '
        "--section nbody-5000")


def test_epochs_run_reads_the_history_or_zero():
    from nff_vision.report import epochs_run

    assert epochs_run({"history": {"epoch": [1, 2, 20]}}) == 20
    assert epochs_run({"history": {"epoch": []}}) == 0 and epochs_run({}) == 0


def test_cached_json_measures_once_and_again_when_the_checkpoint_is_newer(tmp_path):
    import os

    from nff_vision.report import cached_json

    ckpt, out = tmp_path / "model.pt", tmp_path / "res.json"
    ckpt.write_bytes(b"weights")
    calls = []
    measure = lambda: calls.append(1) or {"rmse": 0.5}  # noqa: E731
    assert cached_json(out, True, ckpt, measure) == {"rmse": 0.5} and len(calls) == 1  # nothing cached yet
    assert cached_json(out, True, ckpt, measure) == {"rmse": 0.5} and len(calls) == 1  # reused
    assert cached_json(out, False, ckpt, measure) == {"rmse": 0.5} and len(calls) == 2  # no --reuse: measured
    later = out.stat().st_mtime + 10
    os.utime(ckpt, (later, later))  # the checkpoint changed after the measurement
    cached_json(out, True, ckpt, measure)
    assert len(calls) == 3


def test_sections_are_read_by_name_and_their_rows_and_command_found(tmp_path):
    from nff_vision.report import produced_by, read_section, table_row

    doc = tmp_path / "doc.md"
    doc.write_text("<!-- a:begin -->\nProduced today by `python scripts/x.py --y 1` from:\n\n| run | split | v |\n"
                   "| --- | --- | --- |\n| m | within | 0.5 ± 0.1 |\n| m | cross | 0.9 |\n<!-- a:end -->\n")
    a = read_section(doc, "a")
    assert produced_by(a) == "python scripts/x.py --y 1"
    assert table_row(a, "m", "cross") == ["m", "cross", "0.9"]
    with pytest.raises(ValueError, match="no table row starting \\| m \\| test \\|"):
        table_row(a, "m", "test", where="doc.md section a")
    with pytest.raises(ValueError, match="no section <!-- b:begin -->"):
        read_section(doc, "b")


def test_the_readme_headline_is_what_the_results_say():
    # README's headline block is written from docs/RESULTS.md by its script; a result changed without
    # rewriting it fails here
    import subprocess
    import sys

    from nff_vision.report import read_section

    block = subprocess.run([sys.executable, str(REPO / "scripts/results/readme_headline.py"), "--print"], capture_output=True,
                           text=True, check=True).stdout
    for doc in ("README.md", "docs/RESULTS.md"):
        assert read_section(REPO / doc, "headline").strip() == block.strip(), doc
    assert "| PHYRE: AUCCESS, cross-template fold 1" in block and "RPIN 36.58" in block


def test_regenerate_reruns_a_block_with_the_weights_it_read_on_its_day():
    """A block produced while ``models/phyre/nff.pt`` held the sparse model is rerun on ``nff_sparse.pt``;
    one produced since reads the shipped file."""
    ns = runpy.run_path(str(REPO / "scripts/results/regenerate.py"), run_name="regenerate")
    cmd = "python scripts/x.py --run shipped=models/phyre/nff.pt --run other=models/phyre/nff.pt.bak"
    assert ns["as_produced"](cmd, "2026-12-21") == ("python scripts/x.py --run shipped=models/phyre/nff_sparse.pt "
                                                    "--run other=models/phyre/nff.pt.bak")
    assert ns["as_produced"](cmd, "2026-12-25") == cmd
    assert ns["as_produced"](cmd, None) == cmd
