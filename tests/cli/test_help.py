"""Every verb's every flag explains itself in ``--help``."""
import argparse
import subprocess
import sys

import pytest

from nff_vision.cli.main import build_parser


def _verbs(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
    for sub in subs:
        for name, child in sub.choices.items():
            yield from _verbs(child, path + (name,))


def test_every_flag_of_every_verb_has_a_help_text():
    verbs = list(_verbs(build_parser()))
    assert len(verbs) > 20  # every domain's verbs were found
    silent = [f"nff {' '.join(path)} {'/'.join(a.option_strings)}" for path, p in verbs for a in p._actions
              if a.option_strings and a.help in (None, "") and not isinstance(a, argparse._HelpAction)]
    assert not silent, silent


def test_the_command_list_imports_no_domain():
    # `nff --help` and `nff nbody ...` build only what they name: no domain package is imported for the list
    # (a fresh interpreter, so that other tests' imports do not count)
    code = ("import sys; from nff_vision.cli.main import build_parser; p = build_parser(['nbody', 'train']);"
            "print(sorted(p._subparsers._group_actions[0].choices));"
            "print([m for m in sys.modules if m.startswith('nff_vision.domains')])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == str(sorted(["nbody", "iphyre", "phyre", "bench", "checkpoint"]))
    assert out[1] == "[]"


def test_a_named_command_gets_its_verbs_and_the_others_stay_listed():
    p = build_parser(["iphyre", "plan"])
    commands = p._subparsers._group_actions[0].choices
    assert "plan" in commands["iphyre"]._subparsers._group_actions[0].choices
    assert commands["phyre"]._subparsers is None  # listed by name only
    with pytest.raises(SystemExit):
        build_parser(["nbdy"]).parse_args(["nbdy"])  # a misspelt command is still refused by argparse


def test_the_domain_bench_verb_is_the_bench_table_of_that_domain():
    for task in ("nbody", "iphyre"):
        ours = vars(build_parser().parse_args([task, "bench", "--minutes", "5", "--only", "nff"]))
        recorded = vars(build_parser().parse_args(["bench", "table", "--task", task, "--minutes", "5", "--only", "nff"]))
        assert ours["task"] == task
        for k in ("domain", "verb"):
            ours.pop(k), recorded.pop(k)
        assert ours == recorded


def test_every_phyre_verb_of_one_nff_takes_it_as_nff_or_ckpt():
    p = build_parser(["phyre"])
    verbs = (("score", ["--data", "d"]), ("plan", []), ("devbench", []), ("evaluate", ["--data", "d"]),
             ("rollout", ["--task", "00010:000", "--action", "0.5,0.5,0.5", "--out", "r.gif"]),
             ("field", ["--tasks", "00010:000", "--out", "f.png"]))
    for verb, more in verbs:
        for flag in ("--nff", "--ckpt"):
            assert p.parse_args(["phyre", verb, flag, "x.pt", *more]).nff == "x.pt", (verb, flag)
