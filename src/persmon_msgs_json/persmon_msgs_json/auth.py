"""Message authentication at the application layer: HMAC-SHA256 with a team key (no ROS import).

Fast DDS security (SROS2) is not compiled into the PyPI wheels, so with a team key every persmon
message a node publishes carries

    "auth": {"sender": <node name>, "topic": <topic>, "counter": <int>, "hmac": <64 hex digits>}

where ``hmac`` is HMAC-SHA256 (standard library ``hmac``) under the key over the message's
canonical JSON: the whole document with ``auth.hmac`` left out, keys sorted, compact separators,
ASCII only (:func:`canonical`).  The counter increases with every message a sender publishes on a
topic and starts at the sender's wall-clock time in nanoseconds, so a restarted sender goes on
above its previous counters.  A receiver keeps the last counter it accepted per (sender, topic)
and drops a message whose counter is not larger (a replay), one with no ``auth`` (unsigned), and
one whose MAC does not match (forged: wrong key, or altered after signing).  The counter is per
topic, not per sender, because DDS orders samples within a topic, not across topics.

What this does not protect is listed in the README ("Message authentication").
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
import time
from pathlib import Path
from typing import Any

from .schemas import MessageError

MIN_KEY_BYTES = 16


class AuthError(MessageError):
    """A message failed authentication; ``kind`` is ``unsigned``, ``forged`` or ``replayed``."""

    def __init__(self, kind: str, text: str) -> None:
        super().__init__(f"auth: {text}")
        self.kind = kind


def canonical(doc: dict[str, Any]) -> bytes:
    """The bytes the MAC covers: sorted keys, compact separators, ASCII, no NaN."""
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False).encode()


def load_key(path: str | os.PathLike) -> bytes:
    """The team key: the file's contents, surrounding whitespace stripped, at least 16 bytes."""
    try:
        key = Path(path).read_bytes().strip()
    except OSError as exc:
        raise ValueError(f"team_key_file: cannot read {str(path)!r}: {exc.strerror}") from None
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"team_key_file: {str(path)!r} holds {len(key)} bytes, need at least {MIN_KEY_BYTES}")
    return key


def write_key(path: str | os.PathLike) -> Path:
    """A new random team key (64 hex digits) in ``path``, readable by its owner only."""
    p = Path(path)
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(secrets.token_hex(32) + "\n")
    return p


class TeamAuth:
    """Signs what a node publishes and verifies what it receives, with one team key.

    ``counts``: messages ``accepted``, and dropped as ``unsigned``, ``forged`` or ``replayed``.
    """

    def __init__(self, key: bytes, sender: str, start: int | None = None) -> None:
        if len(key) < MIN_KEY_BYTES:
            raise ValueError(f"team key: need at least {MIN_KEY_BYTES} bytes, got {len(key)}")
        self.key = key
        self.sender = sender
        self.start = time.time_ns() if start is None else int(start)
        self.sent: dict[str, int] = {}
        self.last: dict[tuple[str, str], int] = {}
        self.counts = {"accepted": 0, "unsigned": 0, "forged": 0, "replayed": 0}

    def mac(self, doc: dict[str, Any]) -> str:
        return hmac.new(self.key, canonical(doc), hashlib.sha256).hexdigest()

    def sign(self, doc: dict[str, Any], topic: str) -> dict[str, Any]:
        """``doc`` (already JSON-shaped: what ``json.loads`` gives back) with its ``auth`` field."""
        counter = self.sent[topic] = max(self.sent.get(topic, self.start - 1) + 1, 0)
        out = {k: v for k, v in doc.items() if k != "auth"}
        out["auth"] = {"sender": self.sender, "topic": topic, "counter": counter}
        out["auth"]["hmac"] = self.mac(out)
        return out

    def sign_json(self, text: str, topic: str) -> str:
        """Sign a message's JSON text (parsed first, so the MAC covers exactly what receivers parse)."""
        return json.dumps(self.sign(json.loads(text), topic), separators=(",", ":"), allow_nan=False)

    def verify(self, doc: Any, topic: str) -> None:
        """Raise AuthError unless ``doc`` is signed with the team key for ``topic`` with a fresh counter."""
        try:
            self._verify(doc, topic)
        except AuthError as exc:
            self.counts[exc.kind] += 1
            raise
        self.counts["accepted"] += 1

    def _verify(self, doc: Any, topic: str) -> None:
        a = doc.get("auth") if isinstance(doc, dict) else None
        if a is None:
            raise AuthError("unsigned", "missing (this team requires signed messages)")
        if not isinstance(a, dict) or set(a) != {"sender", "topic", "counter", "hmac"}:
            raise AuthError("forged", "expected {sender, topic, counter, hmac}")
        sender, counter, tag = a["sender"], a["counter"], a["hmac"]
        if (not isinstance(sender, str) or not isinstance(a["topic"], str) or not isinstance(tag, str)
                or isinstance(counter, bool) or not isinstance(counter, int)):
            raise AuthError("forged", "sender, topic and hmac must be strings and counter an integer")
        body = {k: v for k, v in doc.items() if k != "auth"}
        body["auth"] = {"sender": sender, "topic": a["topic"], "counter": counter}
        try:
            good = hmac.compare_digest(self.mac(body), tag)
        except (TypeError, ValueError):  # non-ASCII tag
            good = False
        if not good:
            raise AuthError("forged", f"bad hmac (sender {sender[:40]!r})")
        if a["topic"] != topic:
            raise AuthError("replayed", f"signed for {a['topic'][:40]!r}, received on {topic!r}")
        last = self.last.get((sender, topic))
        if last is not None and counter <= last:
            raise AuthError("replayed", f"counter {counter} of {sender[:40]!r} not above {last}")
        self.last[(sender, topic)] = counter


def main(argv: list[str] | None = None) -> int:
    """``python -m persmon_msgs_json.auth FILE``: write a new random team key to FILE."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m persmon_msgs_json.auth", description=main.__doc__)
    p.add_argument("file")
    args = p.parse_args(argv)
    print(f"wrote a new team key to {write_key(args.file)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
