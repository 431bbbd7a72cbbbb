"""Response cache of the LLM norm, keyed by the prompt, persisted as JSONL.

The key is the SHA-256 of the canonical JSON of (model id, request body):
the request body holds the messages (the prompt) and the decoding settings,
and never an API key. Only validated outputs are stored, one JSON line each
(``{"key": ..., "value": ...}``), appended and flushed at once, so a run that
resumes with the same ``cache_dir`` pays for no prompt twice. A torn last
line (a crash mid-write) is skipped on load.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

FILE_NAME = "llm_cache.jsonl"


def cache_key(model_id: str, payload: dict) -> str:
    blob = json.dumps({"model": model_id, "request": payload}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


class ResponseCache:
    """In-memory dict, mirrored to ``directory/llm_cache.jsonl`` when a directory is given."""

    def __init__(self, directory: str = ""):
        self.path = Path(directory) / FILE_NAME if directory else None
        self._mem: dict[str, object] = {}
        self._fh = None
        self.skipped_lines = 0
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.path.exists():
                with open(self.path, encoding="utf-8") as f:
                    for line in f:
                        try:
                            rec = json.loads(line)
                            self._mem[str(rec["key"])] = rec["value"]
                        except (json.JSONDecodeError, KeyError, TypeError):
                            self.skipped_lines += 1

    def __len__(self) -> int:
        return len(self._mem)

    def __repr__(self) -> str:
        return f"ResponseCache(path={str(self.path) if self.path else None!r}, entries={len(self)})"

    def get(self, key: str):
        return self._mem.get(key)

    def put(self, key: str, value) -> None:
        self._mem[key] = value
        if self.path is None:
            return
        if self._fh is None:
            torn = False
            if self.path.exists() and self.path.stat().st_size > 0:
                with open(self.path, "rb") as f:
                    f.seek(-1, 2)
                    torn = f.read(1) != b"\n"
            self._fh = open(self.path, "a", encoding="utf-8")
            if torn:
                self._fh.write("\n")
        self._fh.write(json.dumps({"key": key, "value": value}, separators=(",", ":")) + "\n")
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
