"""Where a sweep folder lives: a local path, or a URI of a filesystem that pyarrow (or fsspec) understands.

``folder(out)`` gives a ``LocalFolder`` for a path or a ``file://`` URI and a
``RemoteFolder`` for any other URI: ``s3://``, ``gs://``, ``abfs://``, ``hdfs://``
(``pyarrow.fs.FileSystem.from_uri``), else any scheme of fsspec when it is
installed (``memory://``, ...; wrapped in ``pyarrow.fs.PyFileSystem``). Files are
named relative to the folder, with ``/``.

Every write replaces a whole file so that a reader, or a run killed at any
moment, sees the old complete file or the new one:

- local: a ``.``-prefixed temporary in the same folder, fsynced, ``os.replace``d
  (atomic on POSIX) and the folder fsynced (``afcjax.io.files.atomic_write``);
- HDFS: a temporary renamed over the file (HDFS renames are atomic);
- object stores (and every other filesystem): the bytes in one output stream,
  which the store publishes as one object when the stream closes (a single PUT,
  or a multipart upload completed in one call): there is no rename to rely on.

``RemoteFolder.create`` makes a file only where none exists (the sweep's lock
on a URI; a local folder's is ``afcjax.sweep.lock``): there is no atomic create
on an object store, so it writes, waits ``SETTLE_S`` and reads back, and only
the last of several simultaneous writers finds its own bytes.

Every operation names files inside the folder: the folder's path is never a
pattern (``list`` matches names read from the folder itself), so a folder named
``v[1]`` or ``a *?`` cannot reach a sibling.
"""
from __future__ import annotations

import contextlib
import fnmatch
import functools
import os
import shutil
import time

import pyarrow as pa
import pyarrow.fs as pafs

from afcjax.io.files import atomic_write
from afcjax.validation import ParameterError

SETTLE_S = 1.0  # s between writing a lock object and reading it back (RemoteFolder.create)


class LocalFolder:
    """A folder on a local (POSIX) filesystem, NFS included; ``root`` is its path."""

    local = True

    def __init__(self, root: str):
        self.root = root

    def where(self, name: str = "") -> str:
        """The path of ``name`` (the folder itself for ""), for messages and local readers."""
        return os.path.join(self.root, name) if name else self.root

    def exists(self, name: str = "") -> bool:
        return os.path.isdir(self.root) if not name else os.path.exists(self.where(name))

    def makedirs(self) -> str | None:
        """Create the folder and its missing ancestors; returns the outermost folder this call created (None: none,
        it existed). ``ParameterError`` naming ``--out`` when one cannot be made (a name or a path too long, no
        permission), after removing those this call made."""
        missing, path = [], os.path.abspath(self.root)
        while not os.path.isdir(path):
            missing.append(path)
            path = os.path.dirname(path)
        top = None
        for path in reversed(missing):
            try:
                os.mkdir(path)
            except FileExistsError:
                continue  # made meanwhile by another process: not this call's to remove
            except OSError as exc:
                if top is not None:
                    shutil.rmtree(top, ignore_errors=True)
                raise ParameterError(f"--out {self.root!r}: cannot create the folder {path!r} "
                                     f"({exc.strerror})") from None
            top = top or path
        return top

    def read(self, name: str) -> bytes:
        with open(self.where(name), "rb") as f:
            return f.read()

    def write(self, name: str, data: bytes) -> None:
        """Replace ``name`` with ``data`` whole (``atomic_write``); an OSError names the file (a full disk's
        ENOSPC comes from a write that names none)."""
        def put(tmp: str) -> None:
            with open(tmp, "wb") as f:
                f.write(data)

        try:
            atomic_write(self.where(name), put)
        except OSError as exc:
            if exc.filename is not None or exc.errno is None:
                raise
            raise OSError(exc.errno, exc.strerror, self.where(name)) from exc

    def delete(self, name: str) -> None:
        """Remove a file; a missing one is no error."""
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.where(name))

    def list(self, sub: str, pattern: str) -> list[str]:
        """Names (relative to the folder) of the files in ``sub`` whose name matches the glob ``pattern``, sorted."""
        try:
            entries = list(os.scandir(self.where(sub)))
        except (FileNotFoundError, NotADirectoryError):
            return []
        return sorted(os.path.join(sub, e.name) if sub else e.name for e in entries
                      if e.is_file() and fnmatch.fnmatchcase(e.name, pattern))

    def walk(self, sub: str) -> list[str]:
        """Names (relative to the folder, with ``/``) of every file under ``sub``, at any depth, sorted."""
        found = []
        for top, _, names in os.walk(self.where(sub)):
            rel = os.path.relpath(top, self.root).replace(os.sep, "/")
            found += [name if rel == "." else f"{rel}/{name}" for name in names]
        return sorted(found)

    def remove_all(self, top: str | None = None) -> None:
        """Remove the folder, or ``top``: what ``makedirs`` created (the folder and the ancestors it made)."""
        shutil.rmtree(top or self.root, ignore_errors=True)


class RemoteFolder:
    """A folder on a ``pyarrow.fs.FileSystem`` (``path`` inside it); ``uri`` names it in messages."""

    local = False

    def __init__(self, uri: str, fs: pafs.FileSystem, path: str):
        self.uri, self.fs, self.path = uri.rstrip("/"), fs, path.rstrip("/")
        self._rename = fs.type_name == "hdfs"  # atomic renames: write a temporary and move it

    def where(self, name: str = "") -> str:
        return f"{self.uri}/{name}" if name else self.uri

    def _path(self, name: str) -> str:
        return f"{self.path}/{name}" if name else self.path

    def exists(self, name: str = "") -> bool:
        kind = self.fs.get_file_info(self._path(name)).type
        return kind == pafs.FileType.Directory if not name else kind != pafs.FileType.NotFound

    def makedirs(self) -> str | None:
        """Create the folder; returns its path if it did not exist."""
        existed = self.exists()
        self.fs.create_dir(self.path, recursive=True)
        return None if existed else self.path

    def read(self, name: str) -> bytes:
        with self.fs.open_input_stream(self._path(name)) as f:
            return f.read()

    def write(self, name: str, data: bytes) -> None:
        target = self._path(name)
        if self._rename:
            folder, _, base = target.rpartition("/")
            tmp = f"{folder}/.{base}.tmp-{os.getpid()}"
            self._put(tmp, data)
            self.fs.move(tmp, target)
        else:
            self._put(target, data)

    def _put(self, path: str, data: bytes) -> None:
        with self.fs.open_output_stream(path) as f:
            f.write(data)  # whole file, one stream: published when it closes

    def create(self, name: str, data: bytes) -> bool:
        if self.exists(name):
            return False
        self.write(name, data)
        time.sleep(SETTLE_S)  # a writer that checked at the same moment has written by now
        return self.read(name) == data

    def delete(self, name: str) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.fs.delete_file(self._path(name))

    def list(self, sub: str, pattern: str) -> list[str]:
        infos = self.fs.get_file_info(pafs.FileSelector(self._path(sub), allow_not_found=True))
        return sorted(f"{sub}/{i.base_name}" if sub else i.base_name for i in infos
                      if i.type == pafs.FileType.File and fnmatch.fnmatchcase(i.base_name, pattern))

    def walk(self, sub: str) -> list[str]:
        infos = self.fs.get_file_info(pafs.FileSelector(self._path(sub), allow_not_found=True, recursive=True))
        return sorted(i.path[len(self.path) + 1:] for i in infos if i.type == pafs.FileType.File)

    def remove_all(self, top: str | None = None) -> None:
        with contextlib.suppress(FileNotFoundError, OSError):
            self.fs.delete_dir(top or self.path)


def is_uri(out: str) -> bool:
    """Whether ``out`` is a URI (``scheme://...``) rather than a local path."""
    scheme, sep, _ = out.partition("://")
    return bool(sep) and scheme.replace("+", "").replace("-", "").isalnum()


@functools.lru_cache(maxsize=64)
def folder(out: str) -> LocalFolder | RemoteFolder:
    """The folder ``out`` names (module docstring); ``ParameterError`` naming ``--out`` for a URI whose
    filesystem cannot be opened."""
    if not is_uri(out):
        return LocalFolder(out)
    if out.startswith("file://"):
        return LocalFolder(pafs.FileSystem.from_uri(out)[1])
    try:
        fs, path = pafs.FileSystem.from_uri(out)
    except pa.ArrowInvalid:  # a scheme pyarrow does not know: fsspec's, if it is installed
        try:
            import fsspec
            from pyarrow.fs import FSSpecHandler, PyFileSystem
        except ImportError:
            raise ParameterError(f"--out {out!r}: pyarrow does not know this scheme and fsspec (which may) is not "
                                 "installed") from None
        try:
            spec_fs, path = fsspec.core.url_to_fs(out)
        except (ValueError, ImportError) as exc:
            raise ParameterError(f"--out {out!r}: no filesystem for it ({exc})") from None
        fs = PyFileSystem(FSSpecHandler(spec_fs))
    except OSError as exc:  # e.g. credentials or network (S3 resolves the bucket's region here)
        raise ParameterError(f"--out {out!r}: cannot open its filesystem ({exc})") from None
    return RemoteFolder(out, fs, path)
