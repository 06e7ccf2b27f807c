"""Content-addressed cache of VLM replies, so a cached run replays step for step without a network.

Key: sha256 of the model, the full messages (image data URLs, hence the image bytes, included), the
temperature and max_tokens. One JSON file per key (``<dir>/<key[:2]>/<key>.json``), written atomically.
Failed requests are cached too (``ok: false``): a replay then falls back exactly where the original run
did. Entries hold the reply text and token counts only, never the images; the API key is redacted should a
server echo it.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

from conav.core.errors import InputError
from conav.planning.vlm.log import redact

CACHE_MODES = ("off", "read", "write", "readwrite")


def request_key(model: str, messages: list[dict[str, Any]], temperature: float, max_tokens: int) -> str:
    payload = {"model": model, "messages": messages, "temperature": temperature, "max_tokens": max_tokens}
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


class ReplyCache:
    """Replies by request key. ``read``: use entries, write none; ``write``: always ask, store replies."""

    def __init__(self, cache_dir: str | None, mode: str, secrets: tuple[str, ...] = ()) -> None:
        if mode not in CACHE_MODES:
            raise InputError(f"vlm.cache_mode: unknown mode {mode!r} (choose from {', '.join(CACHE_MODES)})")
        if mode != "off" and not cache_dir:
            raise InputError(f"vlm.cache_dir: cache mode {mode!r} needs a cache directory (--vlm-cache DIR)")
        self.mode = mode
        self.secrets = tuple(s for s in secrets if s and len(s) >= 4)
        self.dir = Path(cache_dir) if cache_dir else None
        if self.dir is not None and mode in ("write", "readwrite"):
            try:
                self.dir.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise InputError(f"vlm.cache_dir: cannot create {self.dir}: {exc}") from None
        if self.dir is not None and mode == "read" and not self.dir.is_dir():
            raise InputError(f"vlm.cache_dir: {self.dir} does not exist (cache mode 'read')")

    @property
    def reads(self) -> bool:
        return self.mode in ("read", "readwrite")

    @property
    def writes(self) -> bool:
        return self.mode in ("write", "readwrite")

    def path(self, key: str) -> Path:
        assert self.dir is not None
        return self.dir / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        if not self.reads:
            return None
        path = self.path(key)
        try:
            with path.open(encoding="utf-8") as fh:
                entry = json.load(fh)
        except FileNotFoundError:
            return None
        except (OSError, json.JSONDecodeError):
            return None  # a damaged entry counts as a miss (and is rewritten in readwrite mode)
        return entry if isinstance(entry, dict) and entry.get("key") == key else None

    def put(self, key: str, entry: dict[str, Any]) -> None:
        if not self.writes:
            return
        path = self.path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        record = {"key": key, **redact(entry, self.secrets)}
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".json", dir=path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(record, fh, sort_keys=True, indent=1)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
