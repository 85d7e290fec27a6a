"""STATUSTEXT chunking (MAVLink 2): a long text goes out as 50-character chunks under one id (pure)."""

from __future__ import annotations

STATUSTEXT_CHARS = 50


class StatusTextChunker:
    def __init__(self):
        self._last_id = 0

    def encode(self, mav, severity: int, text: str) -> list:
        """The STATUSTEXT messages that carry `text`; a text that fills its last chunk exactly is
        ended by an empty one, and a text of one chunk has id 0, as the spec asks."""
        chunks = [text[i:i + STATUSTEXT_CHARS] for i in range(0, len(text), STATUSTEXT_CHARS)] or [""]
        if len(chunks) > 1 and len(chunks[-1]) == STATUSTEXT_CHARS:
            chunks.append("")
        self._last_id = self._last_id % 0xFFFF + 1
        ident = self._last_id if len(chunks) > 1 else 0
        return [mav.statustext_encode(severity, chunk.encode(), ident, index) for index, chunk in enumerate(chunks)]
