"""Every verb's every flag explains itself in ``--help``."""
import argparse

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
