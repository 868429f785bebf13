"""``nff <domain> <verb>``."""
from __future__ import annotations

import argparse
import sys

from ..config import ConfigTypeError
from ..core.parallel import from_environment
from . import bench, checkpoint, iphyre, nbody, phyre


COMMANDS = (nbody, iphyre, phyre, bench, checkpoint)  # each: NAME, HELP, add_parser(sub)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The ``nff`` parser. Without ``argv``, every command's verbs; with it, only those of the command it
    names (the first word not an option): the others are listed by name and help text, so ``nff --help``
    and ``nff nbody ...`` never import a domain they do not use."""
    p = argparse.ArgumentParser(prog="nff", description="Neural Force Fields: learn, predict, plan.")
    sub = p.add_subparsers(dest="domain", required=True)
    named = None if argv is None else next((a for a in argv if not a.startswith("-")), "")
    for command in COMMANDS:
        if named is None or command.NAME == named:
            command.add_parser(sub)
        else:
            sub.add_parser(command.NAME, help=command.HELP)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)
    from ..runtime import configure

    configure()
    try:
        with from_environment():  # a torchrun process group, if this process was launched by one
            args.func(args)
    except (ValueError, KeyError, FileNotFoundError, RuntimeError, ConfigTypeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
