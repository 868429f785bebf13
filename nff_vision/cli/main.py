"""``nff <domain> <verb>``."""
from __future__ import annotations

import argparse
import sys

from ..config import ConfigTypeError
from ..core.parallel import from_environment
from . import bench, checkpoint, iphyre, nbody, phyre


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="nff", description="Neural Force Fields: learn, predict, plan.")
    sub = p.add_subparsers(dest="domain", required=True)
    nbody.add_parser(sub)
    iphyre.add_parser(sub)
    phyre.add_parser(sub)
    bench.add_parser(sub)
    checkpoint.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
