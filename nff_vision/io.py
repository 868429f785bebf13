"""Atomic, reproducible file writes: a crash mid-write never leaves a truncated file where a good one stood,
and the same arrays always give the same bytes (no timestamps), so checksums identify content."""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np


class DataFileError(ValueError):
    """A data file that is missing, corrupt or mis-shaped; the message names the file and field."""


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yields a temporary path beside ``path``; on success it replaces ``path`` in one rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix or path.suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_json(path: str | os.PathLike, obj: Any) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def read_json(path: str | os.PathLike) -> Any:
    """Reads a JSON file; a corrupt one raises ``DataFileError`` naming it."""
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise DataFileError(f"{path}: not valid JSON ({e})") from e


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray], level: int = 6) -> str:
    """Writes a compressed ``.npz`` atomically and byte-reproducibly; returns its sha256.

    ``np.savez_compressed`` stamps each member with the current time; here every member carries the
    same fixed date, so equal arrays always produce equal files.
    """
    with atomic_path(path, suffix=".npz") as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=level) as zf:
            for name, arr in arrays.items():
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=False)
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, buf.getvalue(), compresslevel=level)
    return sha256_file(path)


def read_npz(path: str | os.PathLike, fields: tuple[str, ...] = (), sha256: str | None = None,
             skip: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Reads a whole ``.npz`` but the arrays named in ``skip`` (never decompressed); ``DataFileError`` naming
    the file if it is missing, unreadable, fails its checksum or lacks one of ``fields``."""
    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"{path}: no such file")
    if sha256 is not None and sha256_file(path) != sha256:
        raise DataFileError(f"{path}: checksum mismatch (file is corrupt or was changed); regenerate it")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files if k not in skip}
    except Exception as e:  # noqa: BLE001 - any read failure means a corrupt file
        raise DataFileError(f"{path}: not a readable .npz file ({type(e).__name__}: {e})") from e
    missing = [f for f in fields if f not in arrays and f not in skip]
    if missing:
        raise DataFileError(f"{path}: missing field(s) {missing}")
    return arrays


def check_arrays(a: dict[str, np.ndarray], where: str, what: str, fields: tuple[str, ...],
                 shapes: dict[str, tuple[int, ...]], floats: tuple[str, ...]) -> None:
    """The checks every trajectory file format shares; ``DataFileError`` names the file and the field.

    Every name of ``fields`` is present, each of ``shapes`` has that shape, and each of ``floats`` is a
    floating-point array without NaN or inf.
    """
    missing = [f for f in fields if f not in a]
    if missing:
        raise DataFileError(f"{where}: missing field(s) {missing}; {what} needs {list(fields)}")
    for f, shape in shapes.items():
        if a[f].shape != shape:
            raise DataFileError(f"{where}: field {f!r} must have shape {shape}, got {a[f].shape}")
    for f in floats:
        if not np.issubdtype(a[f].dtype, np.floating):
            raise DataFileError(f"{where}: field {f!r} must be floating point, got {a[f].dtype}")
        if not np.isfinite(a[f]).all():
            raise DataFileError(f"{where}: field {f!r} contains NaN or inf")
