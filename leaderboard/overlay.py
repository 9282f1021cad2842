"""An in-memory copy of a results store, for a reader that adds rows of its own.

``harness leaderboard`` and ``harness report`` show the reference runs beside the user's
own: they are recorded into a :class:`StoreCopy` of the user's store, never into the
user's file, which a read must leave as it was. The copy is a snapshot (SQLite's backup
API: consistent even while a training run writes the file); the paths it holds still
read against the original results directory, so run directories (an episode's GIF)
are found where they are.

What must not live here: anything about what the added rows are.
"""

from __future__ import annotations

import os
from pathlib import Path

from leaderboard.store import Store


class StoreCopy(Store):
    """A :class:`Store` in memory holding what ``source`` holds (nothing when None);
    writes to it stay in memory. ``root``: the results directory that relative paths
    read against (default: ``source``'s directory)."""

    def __init__(self, source: Store | None = None, root: str | os.PathLike | None = None):
        if root is None and source is not None:
            root = source._root()
        self._copy_root = None if root is None else Path(root).resolve()
        self.source_path = None if source is None else source.path
        """The file copied (None: none was), for what a page says it was built from."""
        super().__init__(":memory:")
        if source is not None:
            source.conn.backup(self.conn)

    def _root(self) -> Path | None:
        # Store reads paths against its file's directory; a copy has no file.
        return self._copy_root
