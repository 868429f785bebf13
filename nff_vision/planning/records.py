"""The record of a planning run, one format for every planner: resumable after any kill, and sharded.

A run directory holds a header (``plan.json``: what the run is — its config, the checkpoints' sha256) and one
file per item (a task, a game), written atomically once the item is done. A killed run is started again with
the same command and plans only the items that have no file; ``shard = (i, n)`` plans every n-th item from
the i-th, so shards run side by side (processes or machines) into one directory; a report reads the files
once every item has one. A run only resumes with the header it was started with.
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..io import write_json

Check = Callable[[dict, dict], None]  # check(old, new): raises ValueError where a run may not resume


def same_header(old: dict, new: dict) -> None:
    """The default ``Check``: the headers must be equal (as JSON)."""
    if old != json.loads(json.dumps(new)):
        raise ValueError("it holds a run with other settings or models; resume it with the same ones, or use "
                         "another output directory")


def parse_shard(shard: tuple[int, int] | str) -> tuple[int, int]:
    """``(i, n)`` from ``(i, n)`` or ``"i/n"``, with ``0 <= i < n``; a bad one named."""
    try:
        i, n = (int(x) for x in shard.split("/")) if isinstance(shard, str) else (int(shard[0]), int(shard[1]))
    except (ValueError, TypeError):
        raise ValueError(f"--shard {shard!r}: expected i/n, e.g. 0/2") from None
    if not 0 <= i < n:
        raise ValueError(f"--shard {i}/{n}: need 0 <= i < n")
    return i, n


@dataclasses.dataclass
class RunRecords:
    """The files of one run directory: ``root/header`` and one file per item under ``root/items``, named after
    the item (``00010:025`` -> ``00010-025``) with ``suffix``."""

    root: Path
    header: str = "plan.json"
    items: str = ""  # subdirectory of the item files ("" = root itself)
    suffix: str = ".json"
    what: str = "items"  # what an item is, in messages ("tasks", "games")

    def __post_init__(self) -> None:
        self.root = Path(self.root)

    def path(self, item: str) -> Path:
        return self.root / self.items / (item.replace(":", "-") + self.suffix)

    def begin(self, header: dict[str, Any], check: Check = same_header) -> dict | None:
        """Writes the header of a new run, or checks an existing one against it (``check`` raises where the
        run may not resume, saying what to do; its message is prefixed with the file). Returns the existing
        header, if any."""
        path = self.root / self.header
        if not path.exists():
            write_json(path, header)
            return None
        old = json.loads(path.read_text())
        try:
            check(old, header)
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None
        return old

    def pending(self, items: Sequence[str], shard: tuple[int, int] = (0, 1)) -> list[str]:
        """This shard's items (every n-th from the i-th) that have no file yet, in order."""
        i, n = parse_shard(shard)
        return [t for t in list(items)[i::n] if not self.path(t).exists()]

    def require(self, items: Sequence[str]) -> None:
        """``FileNotFoundError`` naming what is missing unless every item has its file."""
        missing = [t for t in items if not self.path(t).exists()]
        if missing:
            raise FileNotFoundError(f"{self.root}: {len(missing)} of {len(items)} {self.what} have no record yet "
                                    f"(e.g. {missing[:3]}); run the remaining shards first")

    def write(self, item: str, record: dict[str, Any]) -> None:
        """An item's JSON record, atomically."""
        write_json(self.path(item), record)

    def read(self, item: str, field: str) -> dict[str, Any]:
        """An item's JSON record, which must hold ``field``; a corrupt one is named with what to do."""
        path = self.path(item)
        try:
            rec = json.loads(path.read_text())
            rec[field]  # noqa: B018 - the field every record has
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"planning record {path} is corrupt ({type(e).__name__}: {e}); delete it and rerun "
                             "the same command to redo that item") from None
        return rec
