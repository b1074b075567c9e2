"""File input and output shared by every subsystem: JSON reading with file/line errors, and atomic
output (write to a temporary file, then rename)."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish(tmp: str, path: Path) -> None:
    """Give the temporary file the mode a plain open() would have, then rename it into place."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


def atomic_write_text(path, text: str) -> None:
    """Write `text` to `path` atomically (a reader sees the old file or the whole new one)."""
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path, data: bytes) -> None:
    """Write `data` to `path` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        _publish(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_json(path, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def atomic_savefig(fig, path, **kw) -> None:
    """Save a matplotlib figure atomically as PNG."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", **kw)
        _publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_json(path, error: type[Exception], what: str = "file"):
    """The parsed JSON of `path`; unreadable or invalid files raise `error` naming the file (and
    the line of a syntax error)."""
    p = Path(path)
    text = read_text(p, error, what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{p}: line {e.lineno}: invalid JSON ({e.msg})") from None


def read_text(path, error: type[Exception], what: str = "file") -> str:
    """The text of `path`; an unreadable file raises `error` naming it."""
    p = Path(path)
    try:
        return p.read_text()
    except OSError as e:
        raise error(f"{p}: cannot read {what} ({e.strerror})") from None
    except UnicodeDecodeError:
        raise error(f"{p}: {what} is not a text file") from None
