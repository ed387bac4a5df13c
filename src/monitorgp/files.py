"""Reading the small text files a user gives (programs, experiment files, configs) safely.

A path on a command line can name anything: a FIFO nobody writes to (a plain ``open`` blocks
forever), a device such as /dev/zero (``read`` never ends, and its reported size is 0), a
directory, a file of gigabytes or one still growing. :func:`read_text` opens without blocking,
accepts regular files only, and reads at most ``limit`` + 1 bytes whatever the file claims, so
none of those can hang a command or exhaust its memory; every refusal is one line naming the file.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

__all__ = ["MAX_TEXT_BYTES", "FileInputError", "file_kind", "path_problem", "read_text"]

#: The largest text input accepted: a hand-written program has a few hundred lines, an
#: experiment or config file a few dozen.
MAX_TEXT_BYTES = 1 << 20


class FileInputError(ValueError):
    """An input file that cannot be used; the message is one line naming the file."""


def file_kind(mode: int) -> str:
    """What a stat mode is, in words, for messages about anything but a regular file."""
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def read_text(path: str | os.PathLike[str], what: str = "file", limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the regular file ``path``, of at most ``limit`` bytes.

    ``what`` names the file in messages ("program file", "experiment file").
    """
    name = os.fspath(path)
    try:
        # O_NONBLOCK: opening a FIFO for reading returns at once instead of waiting for a writer.
        fd = os.open(name, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise FileInputError(f"{name}: no such {what}") from None
    except OSError as exc:
        raise FileInputError(f"{name}: cannot read {what} ({exc.strerror or exc})") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise FileInputError(f"{name}: {file_kind(mode)}, not a {what}")
        os.set_blocking(fd, True)
        chunks, size = [], 0
        while size <= limit:  # bounded, whatever st_size says (a file may grow while it is read)
            chunk = os.read(fd, limit + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise FileInputError(f"{name}: cannot read {what} ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    if size > limit:
        raise FileInputError(f"{name}: a {what} of at most {_size(limit)} is expected, this one is larger")
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileInputError(f"{name}: not a text file (byte {exc.start} is not UTF-8)") from None


def path_problem(path: Path) -> str | None:
    """Why an existing ``path`` cannot be a file monitorgp writes or reads (a directory, a FIFO, a
    device), or None if it is a regular file or does not exist."""
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"cannot be examined ({exc.strerror or exc})"
    return None if stat.S_ISREG(mode) else f"is {file_kind(mode)}"


def _size(limit: int) -> str:
    return f"{limit // 2**20} MiB" if limit >= 2**20 and limit % 2**20 == 0 else f"{limit} bytes"
