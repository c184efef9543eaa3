"""The write-ahead journal of a library being built: ``<library>.journal``, JSON lines.

append_trial returns only after its row is one complete line here (one os.write of the whole
line, then fsync), so a process killed at any instant leaves every returned row in the
journal and at most one torn last line, which has no newline and is dropped on reopening.
The first line names the library (its ``library_id``), so a stale journal of another file
is refused instead of replayed. An exclusive flock on the journal makes a second writer fail
fast; the kernel drops the lock when the writer dies, even by SIGKILL.
"""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path

from graspdb.databases.schema import JOURNAL_SCHEMA, LibraryError


class Journal:
    """Exclusive, append-only log of rows not yet in the HDF5 file."""

    def __init__(self, path: Path, fsync: bool = True):
        self.path, self.fsync = path, fsync
        self.fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            raise LibraryError(f"{path}: the library is open for writing by another process "
                               "(one writer per library; readers may open it with mode='r')")
        self._header_end = 0

    def start(self, library_id: str) -> None:
        """Empty the journal and name the library it belongs to."""
        os.ftruncate(self.fd, 0)
        self._header_end = self._write({"journal": JOURNAL_SCHEMA, "library_id": library_id})

    def load(self, library_id: str) -> list[dict]:
        """The complete records of the journal; a torn last line is cut off the file."""
        os.lseek(self.fd, 0, os.SEEK_SET)
        chunks = []
        while chunk := os.read(self.fd, 1 << 20):
            chunks.append(chunk)
        data = b"".join(chunks)
        if not data:
            self.start(library_id)
            return []
        end = data.rfind(b"\n") + 1  # bytes after the last newline: a write cut short
        if end == 0:  # not even the header is complete: nothing was journaled
            self.start(library_id)
            return []
        lines = data[:end].split(b"\n")[:-1]
        try:
            head, *records = [json.loads(line) for line in lines]
        except ValueError as exc:  # a complete line never fails: the file was damaged
            raise LibraryError(f"{self.path}: damaged journal ({exc}); move it away to open "
                               "the library without the rows it holds") from exc
        if head.get("journal") != JOURNAL_SCHEMA or head.get("library_id") != library_id:
            raise LibraryError(f"{self.path}: journal of another library ({head}); valid: "
                               f"{JOURNAL_SCHEMA!r} of library_id {library_id!r}. Move it away "
                               "if that library is gone")
        self._header_end = len(lines[0]) + 1
        if end < len(data):
            os.ftruncate(self.fd, end)
        return records

    def append(self, record: dict) -> None:
        self._write(record)

    def _write(self, record: dict) -> int:  # O_APPEND: every write lands at the end
        line = (json.dumps(record, separators=(",", ":")) + "\n").encode()
        view = memoryview(line)
        while view:  # regular files write it all at once; loop for the rare short write
            view = view[os.write(self.fd, view):]
        if self.fsync:
            os.fsync(self.fd)
        return len(line)

    def reset(self) -> None:
        """Drop the records (they are in the HDF5 file now), keep the header."""
        os.ftruncate(self.fd, self._header_end)
        if self.fsync:
            os.fsync(self.fd)

    def close(self) -> None:
        """Release the lock; remove the journal if it holds no rows (nothing is lost)."""
        size = os.fstat(self.fd).st_size
        if size == 0 or size == self._header_end:
            self.path.unlink(missing_ok=True)  # while still locked: no writer sees it half gone
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
