"""Output directories that lose nothing, and strict JSON.

Every command that writes files (``simulate``, ``reproduce``, ``curves``, ``mitigations``,
``falsify``, ``paper``) writes them through one :class:`OutputDir`:

* it writes only its own files, each one first into a hidden staging folder inside the output
  directory and then moved into place with :func:`os.replace` (atomic on one file system), so
  an interrupted command leaves either the old file or the new one, never half a file; and
  the files of one staging folder go in as a set: a Ctrl-C during the moves is held until
  they are done, and any error during them puts the previous files back (the folder then
  holds the previous run, not a mix of two);
* it keeps a manifest, ``.ephemeral-outputs.json`` in the output directory, of every file it
  wrote (relative path, size, SHA-256, command, time). A file that is already where the
  command's own would go and is not in the manifest with the same content (a user's file, or
  one of ours the user has since edited) is *foreign*: the command refuses with
  :class:`OutputConflictError` before it computes anything, unless ``force=True``
  (``--force``), which overwrites exactly those paths and nothing else;
* it removes nothing but its own staging folders and, through :meth:`OutputDir.retire`, files
  that the manifest says it wrote and that are unchanged since;
* files and folders follow the user's umask (``0o666 & ~umask`` for files, ``0o777 & ~umask``
  for folders).

Resumable caches (the sweep folders of ``curves`` and ``mitigations``) are folders the command
owns as a whole: :meth:`OutputDir.claim_dir` records them in the manifest before the first
point is written, and refuses a folder of that name that the manifest does not list.

JSON written by the toolkit is strict (RFC 8259): :func:`strict_json` replaces NaN and
infinities by ``null``. A ``null`` where a number is expected therefore means "no finite
value" and keeps the unit of the field; for example ``altimeter.max_range = null`` is an
unlimited range (m), and ``radius_ok_fraction = null`` is a run too short to have samples
after the settling window.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

__all__ = [
    "MANIFEST",
    "OutputConflictError",
    "OutputDir",
    "OutputNotWritableError",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_writable",
    "dumps_json",
    "file_mode",
    "output_dir",
    "strict_json",
]

MANIFEST = ".ephemeral-outputs.json"
_FORMAT = "ephemeral-flocking outputs"
_STAGING_PREFIX = ".ephemeral-staging-"


class OutputConflictError(FileExistsError):
    """A path where a command would write holds something the command did not write."""


class OutputNotWritableError(PermissionError):
    """The output folder, or the folder it would be created in, cannot be written."""


def check_writable(root: str | os.PathLike[str]) -> None:
    """Check, before any work, that the folder ``root`` can be written or created.

    The nearest existing folder at or above ``root`` must allow writing and entering
    (:func:`os.access` with ``W_OK | X_OK``): ``root`` itself when it exists, else the folder
    its missing parents would be created in. Nothing is created or written.

    Parameters
    ----------
    root : str or Path
        The output folder (``--out``).

    Raises
    ------
    OutputNotWritableError
        That folder is not writable (a :class:`PermissionError`; the message names the folder
        and asks for another ``--out``, no raw ``[Errno 13]``).
    NotADirectoryError
        ``root`` or the nearest existing path above it is a file.

    Examples
    --------
    >>> import tempfile
    >>> check_writable(Path(tempfile.mkdtemp()) / "new" / "out")  # missing parents are fine
    """
    root = Path(root)
    probe = root
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if not probe.is_dir():
        where = "" if probe == root else f": {probe} is a file"
        raise NotADirectoryError(f"output path {root} is not a directory{where}")
    if not os.access(probe, os.W_OK | os.X_OK):
        where = "it" if probe == root else f"{probe}, the folder it would be created in,"
        raise OutputNotWritableError(
            f"cannot write to output path {root}: {where} is not writable (permission "
            "denied); choose another --out"
        )


def _link_or_copy(src: Path, dst: Path) -> None:
    """A hard link ``dst`` of ``src`` (no data copied), or a copy where links fail."""
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


@contextmanager
def _interrupt_deferred() -> Iterator[None]:
    """Hold a SIGINT (Ctrl-C) that arrives inside the block until the block has finished.

    In the main thread only (elsewhere signals cannot be handled, and the block runs as it
    is). A held SIGINT is delivered on exit to the handler that was installed before, which
    by default raises :class:`KeyboardInterrupt`.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    before = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)
    if held:
        if callable(before):
            before(signal.SIGINT, None)
        elif before == signal.SIG_DFL:
            raise KeyboardInterrupt


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """Permission bits of a new file under the current umask (``0o666 & ~umask``)."""
    return 0o666 & ~_umask()


def strict_json(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, numpy scalars made Python.

    Parameters
    ----------
    value
        Nested dicts, lists, tuples, str, bool, int, float, None, numpy scalars or arrays.

    Returns
    -------
    Any
        The same structure (tuples and arrays become lists), safe for
        ``json.dumps(..., allow_nan=False)``.

    Examples
    --------
    >>> strict_json({"a": float("inf"), "b": [1.0, float("nan")], "c": np.float64(2.5)})
    {'a': None, 'b': [1.0, None], 'c': 2.5}
    """
    if isinstance(value, Mapping):
        return {str(k): strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return [strict_json(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps_json(value: Any, *, indent: int | None = 2, sort_keys: bool = False) -> str:
    """Strict JSON text of ``value`` (non-finite floats as ``null``, see :func:`strict_json`).

    Examples
    --------
    >>> dumps_json({"max_range": float("inf")}, indent=None)
    '{"max_range": null}'
    """
    return json.dumps(strict_json(value), indent=indent, sort_keys=sort_keys, allow_nan=False)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    The file gets the permissions of a new file under the umask; the folder is created if
    missing (under the umask too). Returns the path.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, file_mode())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """UTF-8 text version of :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _rel(text: str | os.PathLike[str]) -> str:
    """Normalised relative POSIX path; rejects absolute paths and ``..``."""
    rel = PurePosixPath(Path(text).as_posix())
    if rel.is_absolute() or ".." in rel.parts or str(rel) in ("", "."):
        raise ValueError(f"output paths must be relative and inside the folder, got {text!r}")
    return str(rel)


class OutputDir:
    """The files one command writes into a user's folder; see the module docstring.

    Parameters
    ----------
    root : str or Path
        The output folder (``--out``). Created, with missing parents, on the first write.
    command : str
        Name recorded in the manifest next to each file (e.g. ``"reproduce"``).
    force : bool
        Overwrite foreign files at the command's own paths instead of refusing.
    planned : iterable of str
        Relative paths of files the command will write, checked now, before any work.
    planned_dirs : iterable of str
        Relative paths of folders the command will own as a whole (:meth:`claim_dir`).
    prefix : str
        Relative folder inside ``root`` that every path of this view is under (used by
        :meth:`sub`).

    Raises
    ------
    NotADirectoryError
        ``root`` exists and is not a folder, or the nearest existing path above it is a file.
    OutputNotWritableError
        ``root``, or the folder it would be created in, is not writable
        (:func:`check_writable`).
    OutputConflictError
        A planned path holds a foreign file or folder (and ``force`` is False), or the
        manifest file exists and is not a manifest.

    Examples
    --------
    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> (d / "thesis.tex").write_text("mine")
    4
    >>> out = OutputDir(d, command="demo", planned=["summary.json"])
    >>> out.write_json("summary.json", {"x": float("inf")}).read_text()
    '{\\n  "x": null\\n}\\n'
    >>> try:
    ...     OutputDir(d, command="demo", planned=["thesis.tex"])
    ... except OutputConflictError as exc:
    ...     print(str(exc).split("; ")[-1])
    choose another --out or pass --force to overwrite
    """

    def __init__(
        self,
        root: str | os.PathLike[str],
        *,
        command: str,
        force: bool = False,
        planned: Iterable[str] = (),
        planned_dirs: Iterable[str] = (),
        prefix: str = "",
    ) -> None:
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise NotADirectoryError(f"output path {self.root} exists and is not a directory")
        check_writable(self.root)  # before any work, not at the first write
        self.command = str(command)
        self.force = bool(force)
        self.prefix = _rel(prefix) if prefix else ""
        self._files: dict[str, dict[str, Any]] = {}
        self._dirs: dict[str, dict[str, Any]] = {}
        self._read_manifest()
        self.check(planned, planned_dirs)

    # -- manifest -------------------------------------------------------------------------

    @property
    def manifest_path(self) -> Path:
        """``root / MANIFEST``."""
        return self.root / MANIFEST

    def _read_manifest(self) -> None:
        path = self.manifest_path
        if not path.exists():
            return
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
                raise ValueError("not a manifest")
            files, dirs = dict(doc["files"]), dict(doc.get("dirs", {}))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise OutputConflictError(
                f"{path} exists but is not this toolkit's manifest ({exc}); move it away"
            ) from exc
        self._files, self._dirs = files, dirs

    def _write_manifest(self) -> None:
        doc = {
            "format": _FORMAT,
            "version": 1,
            "note": "files written by python -m analysis into this folder; do not edit",
            "files": dict(sorted(self._files.items())),
            "dirs": dict(sorted(self._dirs.items())),
        }
        atomic_write_text(self.manifest_path, dumps_json(doc, indent=1))

    def _full(self, rel: str) -> str:
        rel = _rel(rel)
        return f"{self.prefix}/{rel}" if self.prefix else rel

    def sub(self, prefix: str) -> OutputDir:
        """A view of the same folder and manifest whose paths are under ``prefix``."""
        view = object.__new__(OutputDir)
        view.root, view.command, view.force = self.root, self.command, self.force
        view.prefix = self._full(prefix)
        view._files, view._dirs = self._files, self._dirs  # shared: one manifest
        return view

    def path(self, rel: str) -> Path:
        """Where the file ``rel`` of this view lives (for reading it back)."""
        return self.root / self._full(rel)

    @property
    def folder(self) -> Path:
        """The folder of this view (``root`` or ``root / prefix``)."""
        return self.root / self.prefix if self.prefix else self.root

    # -- ownership ------------------------------------------------------------------------

    def _owned_file(self, full: str) -> bool:
        entry = self._files.get(full)
        if entry is None:
            return False
        target = self.root / full
        try:
            if target.stat().st_size != entry.get("bytes"):
                return False
            return _sha256(target) == entry.get("sha256")
        except OSError:
            return False

    def _conflict(self, full: str, *, is_dir: bool) -> tuple[str, bool] | None:
        """Why writing ``full`` would touch something not ours, and whether ``force`` may.

        None when the path is free or ours. The flag is False for what ``force`` may not
        override: a file or link where a folder is needed, a folder where a file goes
        (overwriting those would mean removing them).
        """
        target = self.root / full
        parts = PurePosixPath(full).parts
        for i in range(1, len(parts)):
            parent = self.root.joinpath(*parts[:i])
            if parent.is_symlink() or (parent.exists() and not parent.is_dir()):
                return f"{parent} is not a folder, and this command needs one there", False
        if not target.exists() and not target.is_symlink():
            return None
        if is_dir:
            if target.is_dir() and not target.is_symlink():
                if full in self._dirs:
                    return None
                return f"{target} is a folder this command did not create", True
            return f"{target} is not a folder, and this command needs one there", False
        if target.is_dir() and not target.is_symlink():
            return f"{target} is a folder where this command writes a file", False
        if self._owned_file(full):
            return None
        return f"{target} holds a file this command did not write", True

    def check(self, files: Iterable[str] = (), dirs: Iterable[str] = ()) -> None:
        """Refuse foreign content at the files and folders a command is about to write.

        Raises
        ------
        OutputConflictError
            One line naming the first foreign path, how many there are, and ``--force``.
        """
        found = [c for f in files if (c := self._conflict(self._full(f), is_dir=False))]
        found += [c for d in dirs if (c := self._conflict(self._full(d), is_dir=True))]
        hard = [msg for msg, forcible in found if not forcible]
        if hard or (found and not self.force):
            first = (hard or [msg for msg, _ in found])[0]
            more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
            hint = "move it away" if hard else "choose another --out or pass --force to overwrite"
            raise OutputConflictError(f"{first}{more}; {hint}")

    # -- writing --------------------------------------------------------------------------

    def _mkdirs(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)  # mode 0o777 & ~umask

    def _record(self, full: str) -> None:
        target = self.root / full
        self._files[full] = {
            "bytes": target.stat().st_size,
            "sha256": _sha256(target),
            "command": self.command,
            "written": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        }

    @contextmanager
    def staging(self, *, keep_on_error: bool = False) -> Iterator[Path]:
        """A temporary folder mirroring this view; its files are moved into place on exit.

        Write any files into the yielded folder (sub-folders allowed). On normal exit every
        file is checked (:meth:`check`), then moved to the same relative path in the output
        folder, recorded in the manifest, and the staging folder is removed; the moves are
        all or nothing as far as the file system allows (a SIGINT during them is delivered
        after the last one; an error during them restores the previous files and manifest
        entries and removes the staging folder). If the block
        raises, the staging folder and its files are removed and nothing in the output
        folder changes, unless ``keep_on_error``: then the files written so far are moved
        into place first (for logs that are valid at any point, e.g. one JSON line per
        finished evaluation). If the final check finds a foreign file (one that appeared
        while the command ran), nothing is moved and the staging folder is kept; the error
        names it.
        """
        self._mkdirs(self.root)
        stage = Path(tempfile.mkdtemp(dir=self.root, prefix=_STAGING_PREFIX))
        try:
            yield stage
        except BaseException:
            if keep_on_error:
                self._commit(stage)
            shutil.rmtree(stage, ignore_errors=True)
            raise
        self._commit(stage)

    def _commit(self, stage: Path) -> None:
        rels = sorted(
            p.relative_to(stage).as_posix() for p in stage.rglob("*") if not p.is_dir()
        )
        try:
            self.check(rels)
        except OutputConflictError as exc:
            raise OutputConflictError(f"{exc} (the new files are kept in {stage})") from exc
        try:
            with _interrupt_deferred():  # Ctrl-C here lands after the swap, not inside it
                self._swap_in(stage, rels)
        finally:  # swapped in, or rolled back: the staged run is gone either way
            shutil.rmtree(stage, ignore_errors=True)

    def _swap_in(self, stage: Path, rels: list[str]) -> None:
        """Move every staged file into place, or on any error put the previous files back.

        Each previous file is first hard-linked (else copied) into a backup folder, so every
        path holds a whole file at every moment; if a move fails or is interrupted, the files
        already moved are replaced by their backups (or removed when they are new) and the
        manifest returns to its previous entries. A crash of the process itself (power cut,
        SIGKILL) during the swap can still leave a mix: the file system has no multi-file
        rename.
        """
        backup = Path(tempfile.mkdtemp(dir=self.root, prefix=f"{_STAGING_PREFIX}previous-"))
        previous = dict(self._files)
        done: list[tuple[str, Path | None]] = []
        try:
            for rel in rels:
                full = self._full(rel)
                target = self.root / full
                saved = None
                if target.is_file():
                    saved = backup / rel
                    saved.parent.mkdir(parents=True, exist_ok=True)
                    _link_or_copy(target, saved)
                done.append((full, saved))
                self._move(stage / rel, full)
        except BaseException:
            for full, saved in reversed(done):
                target = self.root / full
                if saved is not None:
                    os.replace(saved, target)
                else:
                    target.unlink(missing_ok=True)
            self._files.clear()
            self._files.update(previous)
            raise
        finally:
            self._write_manifest()
            shutil.rmtree(backup, ignore_errors=True)

    def _move(self, src: Path, full: str) -> None:
        target = self.root / full
        self._mkdirs(target.parent)
        os.chmod(src, file_mode())
        os.replace(src, target)
        self._record(full)

    def write_bytes(self, rel: str, data: bytes) -> Path:
        """Write one file atomically, after the ownership check; returns its path."""
        full = self._full(rel)
        self.check([rel])
        target = atomic_write_bytes(self.root / full, data)
        self._record(full)
        self._write_manifest()
        return target

    def write_text(self, rel: str, text: str) -> Path:
        """UTF-8 text version of :meth:`write_bytes`."""
        return self.write_bytes(rel, text.encode("utf-8"))

    def write_json(self, rel: str, value: Any, *, indent: int | None = 2) -> Path:
        """Strict JSON version of :meth:`write_text` (see :func:`dumps_json`)."""
        return self.write_text(rel, dumps_json(value, indent=indent) + "\n")

    def claim_dir(self, rel: str) -> Path:
        """Own the folder ``rel`` as a whole (a resumable cache); returns its path.

        A folder of that name that the manifest lists is reused as it is (resume); a missing
        one is created and recorded; any other is refused (:class:`OutputConflictError`)
        unless ``force``, which adopts it.
        """
        full = self._full(rel)
        self.check(dirs=[rel])
        target = self.root / full
        self._mkdirs(target)
        if full not in self._dirs:
            self._dirs[full] = {
                "command": self.command,
                "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            }
            self._write_manifest()
        return target

    def retire(self, rel: str) -> bool:
        """Remove the file ``rel`` if the manifest says this toolkit wrote it, unchanged.

        Returns True when it was removed; a foreign or edited file is left alone (False).
        """
        full = self._full(rel)
        if not self._owned_file(full):
            return False
        (self.root / full).unlink()
        del self._files[full]
        self._write_manifest()
        return True


def output_dir(
    out: str | os.PathLike[str] | OutputDir,
    *,
    command: str,
    force: bool = False,
    planned: Iterable[str] = (),
    planned_dirs: Iterable[str] = (),
) -> OutputDir:
    """``out`` itself when it is an :class:`OutputDir` (planned paths checked), else a new one."""
    if isinstance(out, OutputDir):
        out.check(planned, planned_dirs)
        return out
    return OutputDir(out, command=command, force=force, planned=planned, planned_dirs=planned_dirs)
