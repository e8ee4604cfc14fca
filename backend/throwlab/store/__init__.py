"""The store: SQLite metadata (one writer, WAL) and raw files behind :class:`~throwlab.store.raw.RawStore`.

- :mod:`throwlab.store.db` — connections, the single writer, readers;
- :mod:`throwlab.store.migrate` — numbered SQL migrations (``migrations/NNNN_name.sql``);
- :mod:`throwlab.store.raw` — raw session files, content-addressed by SHA-256.
"""
