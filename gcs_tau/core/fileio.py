"""Files in and out: atomic writes, bounded reads, output paths checked before the work, safe names.

Writes go to a temporary file in the destination folder, flushed and fsynced, then
renamed over the destination (atomic on POSIX): a reader never sees a half-written file.
The file gets the mode a plain ``open()`` would give it (``0o666`` minus the umask).

:func:`read_text_file` reads a user's input file with a size limit checked before the read
and an ``InputError`` for everything that can go wrong (missing, a folder, not UTF-8...).
:func:`check_output_file` / :func:`check_output_dir` tell whether an output path can be
written, before a command does its work. :func:`check_name` is the rule for a name that
becomes one component of a path (a vehicle id, a mission name): no traversal.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path

from gcs_tau.core.errors import InputError, quoted

NAME_MAX = 255
"""Bytes of one path component (Linux, macOS; ``os.pathconf`` tells when it can)."""
MAX_NAME_BYTES = 200
"""Bytes of a name that becomes a path component (room left for a suffix such as ``-20260101-120000.csv``)."""


def _umask() -> int:
    """The process umask, read without changing it when the system tells (Linux)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, then rename)."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name[:64]}.", suffix=".tmp", dir=dest.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


# --------------------------------------------------------------------------- reading


def read_text_file(path: str | os.PathLike[str], what: str, max_bytes: int) -> str:
    """The UTF-8 text of the ``what`` file (e.g. ``"mission"``) at ``path``.

    ``InputError`` naming the file when it does not exist, is not a regular file, is larger
    than ``max_bytes`` (checked before reading), cannot be read, or is not UTF-8 (naming the
    line and column of the first bad byte). A UTF-8 byte-order mark is dropped.
    """
    source = str(path)
    try:
        st = os.stat(path)
        if stat.S_ISDIR(st.st_mode):
            raise InputError(f"{source}: a folder, not a {what} file")
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{source}: not a regular file (a {what} file is read from disk)")
        if st.st_size > max_bytes:
            raise InputError(f"{source}: {st.st_size} bytes; a {what} file holds at most {max_bytes} bytes")
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except FileNotFoundError:
        raise InputError(f"{source}: no such {what} file") from None
    except OSError as err:
        raise InputError(f"{source}: cannot read {what} file: {err.strerror or err}") from None
    if len(data) > max_bytes:
        raise InputError(f"{source}: more than {max_bytes} bytes; a {what} file holds at most {max_bytes} bytes")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        col = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
        raise InputError(f"{source}: not UTF-8 text: byte 0x{data[err.start]:02x} at line {line}, column {col}") from None


# --------------------------------------------------------------------------- output paths


def _name_max(folder: Path) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return NAME_MAX


def _check_lengths(p: Path, option: str) -> None:
    """Each component within :data:`NAME_MAX` bytes and the whole within ``PATH_MAX`` (4096),
    checked before anything asks the file system (which would fail with ENAMETOOLONG)."""
    for part in p.parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise InputError(f"{option}: the name {quoted(part)} is longer than {NAME_MAX} bytes")
    if len(os.fsencode(str(p.absolute()))) >= 4096:
        raise InputError(f"{option}: the path is longer than 4096 bytes")


def _check_folder_writable(folder: Path, option: str) -> None:
    """``folder`` exists and takes new files, or can be created (its nearest existing ancestor
    is a folder that takes new files). Probes with a temporary file, removed at once."""
    existing = folder
    missing: list[str] = []
    while not existing.exists():
        if existing.is_symlink():
            raise InputError(f"{option}: {existing} is a dangling symbolic link")
        missing.append(existing.name)
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{option}: {existing} is a file, not a folder")
    limit = _name_max(existing)
    for name in missing:
        if len(os.fsencode(name)) > limit:
            raise InputError(f"{option}: the name {quoted(name)} is longer than {limit} bytes")
    try:
        fd, probe = tempfile.mkstemp(prefix=".gcs-tau-probe-", dir=existing)
    except OSError as err:
        raise InputError(f"{option}: cannot write in {existing}: {err.strerror or err}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def check_output_file(path: str | os.PathLike[str], option: str) -> Path:
    """``path`` as a Path if a file can be written there (``option`` names it in the error).

    ``InputError`` for an empty path, an existing folder, a name longer than the file
    system allows, or a folder that cannot be created or written. Nothing is left behind.
    """
    text = os.fspath(path)
    if not text.strip():
        raise InputError(f"{option}: an empty path; give a file name")
    p = Path(text)
    _check_lengths(p, option)
    if text.endswith(os.sep) or p.is_dir():
        raise InputError(f"{option}: {quoted(text)} is a folder; give a file name")
    folder = p.parent
    _check_folder_writable(folder, option)
    limit = _name_max(folder) if folder.is_dir() else NAME_MAX
    if len(os.fsencode(p.name)) > limit:
        raise InputError(f"{option}: the file name {quoted(p.name)} is longer than {limit} bytes")
    return p


def check_output_dir(path: str | os.PathLike[str], option: str) -> Path:
    """``path`` as a Path if it is a folder that takes new files or can be created (see :func:`check_output_file`)."""
    text = os.fspath(path)
    if not text.strip():
        raise InputError(f"{option}: an empty path; give a folder")
    p = Path(text)
    _check_lengths(p, option)
    if p.exists() and not p.is_dir():
        raise InputError(f"{option}: {quoted(text)} is a file, not a folder")
    _check_folder_writable(p, option)
    return p


# --------------------------------------------------------------------------- names that become paths


def check_name(name: object, what: str) -> str:
    """``name`` if it can be one path component as it is (a vehicle id -> ``<id>.csv``).

    ``InputError`` naming ``what`` for anything that could leave the folder or hide in it:
    empty, ``.``/``..``, a path separator, a NUL or control character, or more than
    :data:`MAX_NAME_BYTES` bytes.
    """
    if not isinstance(name, str) or not name:
        raise InputError(f"{what}: expected a non-empty name, got {quoted(name)}")
    if name in (".", "..") or any(c in name for c in "/\\") or any(ord(c) < 32 or ord(c) == 127 for c in name):
        raise InputError(f"{what}: {quoted(name)} cannot be used as a file name (no '/', '\\', '.', '..' or control characters)")
    if len(name.encode("utf-8", "surrogatepass")) > MAX_NAME_BYTES:
        raise InputError(f"{what}: {quoted(name)} is longer than {MAX_NAME_BYTES} bytes")
    return name


def safe_file_name(text: str, fallback: str = "flight") -> str:
    """``text`` made into one harmless path component: characters other than letters, digits,
    ``_.-`` become ``_``, leading dots are dropped, at most 64 characters (a mission name in a log folder name)."""
    out = "".join(c if (c.isascii() and (c.isalnum() or c in "_.-")) else "_" for c in text[:64]).lstrip(".")
    return out or fallback
