"""The base of persmon's JSON messages: limits, decoding, field checks and the Message class (no ROS).

See :mod:`persmon_msgs_json.schemas` for the message types; both raise :class:`MessageError` naming the field.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

SCHEMA_VERSION = 1


class MessageError(ValueError):
    """A message document is malformed; the text names the field and the problem."""


@dataclass(frozen=True)
class Limits:
    """Size limits checked before any work on a received document (node parameters of the same names).

    ``max_message_bytes``: the UTF-8 length of the JSON text; ``max_depth``: nesting of objects and
    lists; ``max_vertices`` / ``max_edges``: of an instance document (its metric closure costs
    O(n^2) memory); ``max_robots``: entries of a plan; ``max_walk_length``: vertices of one robot's
    walk (also bounds a chain's vertices with ``max_vertices``).  The defaults are two orders of
    magnitude above the largest instance benchmarked (200 vertices, 20 robots).
    """

    max_message_bytes: int = 8 * 2**20
    max_depth: int = 32
    max_vertices: int = 2000
    max_edges: int = 100_000
    max_robots: int = 1000
    max_walk_length: int = 100_000


DEFAULT_LIMITS = Limits()
_INT_BOUND = 2**63


class _DupDict(dict):
    """A parsed JSON object that had a key twice (``dup``: the first such key); refused by check_tree."""

    dup: str = ""


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    d = dict(pairs)
    if len(d) != len(pairs):
        seen: set[str] = set()
        dd = _DupDict(d)
        dd.dup = next(k for k, _ in pairs if k in seen or seen.add(k))  # type: ignore[func-returns-value]
        return dd
    return d


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _tree_fine(doc: Any, max_depth: int) -> bool:
    """True when :func:`check_tree` has nothing to refuse in ``doc``: the same walk without building a path
    for every element (most of check_tree's cost on a long list of numbers).  False on anything it is not
    sure of (a refusal, a dict subclass, a type it does not know): check_tree then walks again, naming the
    path."""
    stack: list[tuple[Any, int]] = [(doc, 0)]
    pop, push = stack.pop, stack.append
    bound = _INT_BOUND
    while stack:
        v, depth = pop()
        tv = type(v)
        if tv is dict:
            if depth >= max_depth:
                return False
            items = v.values()
            for k in v:
                if type(k) is not str:
                    return False
        elif tv is list or tv is tuple:
            if depth >= max_depth:
                return False
            items = v
        elif tv is float:
            if v - v != 0.0:  # NaN or an infinity (inf - inf is NaN)
                return False
            continue
        elif tv is int:
            if not -bound <= v < bound:
                return False
            continue
        else:
            return tv is str or tv is bool or v is None
        for x in items:
            tx = type(x)
            if tx is float:
                if x - x != 0.0:
                    return False
            elif tx is int:
                if not -bound <= x < bound:
                    return False
            elif tx is dict or tx is list or tx is tuple:
                push((x, depth + 1))
            elif not (tx is str or tx is bool or x is None):
                return False
    return True


def check_tree(doc: Any, limits: Limits = DEFAULT_LIMITS) -> None:
    """Refuse what JSON cannot carry or what would hurt later: nesting deeper than ``max_depth``,
    NaN and Infinity, integers of more than 64 bits, duplicated keys.  Iterative (no recursion);
    raises MessageError naming the path (``robots[0].holds[2]: ...``).  A document with nothing to
    refuse passes :func:`_tree_fine` and is walked once, without paths."""
    if _tree_fine(doc, limits.max_depth):
        return
    stack: list[tuple[Any, str, int]] = [(doc, "", 0)]
    while stack:
        v, path, depth = stack.pop()
        if isinstance(v, dict):
            if depth >= limits.max_depth:
                raise MessageError(f"{path or '<document>'}: nested deeper than max_depth={limits.max_depth}")
            if isinstance(v, _DupDict):
                raise MessageError(f"{_join(path, v.dup)}: duplicated key")
            for k, x in v.items():
                if not isinstance(k, str):
                    raise MessageError(f"{path or '<document>'}: object keys must be strings, got {k!r}")
                if isinstance(x, (dict, list, float, int)):
                    stack.append((x, _join(path, k), depth + 1))
        elif isinstance(v, (list, tuple)):
            if depth >= limits.max_depth:
                raise MessageError(f"{path or '<document>'}: nested deeper than max_depth={limits.max_depth}")
            for i, x in enumerate(v):
                if isinstance(x, (dict, list, tuple, float, int)):
                    stack.append((x, f"{path}[{i}]", depth + 1))
        elif isinstance(v, float):
            if not math.isfinite(v):
                raise MessageError(f"{path or '<document>'}: {v!r} is not a JSON number")
        elif isinstance(v, int) and not isinstance(v, bool) and not -_INT_BOUND <= v < _INT_BOUND:
            raise MessageError(f"{path or '<document>'}: integer out of range (more than 64 bits)")


def loads(doc: str | bytes, limits: Limits = DEFAULT_LIMITS, tree: bool = True) -> Any:
    """Parse JSON text for a message: every failure is a MessageError, checked in the order of their
    cost (size, then decoding, then check_tree unless ``tree`` is false: Message.admit runs it after
    the cheap size checks of the message type)."""
    if isinstance(doc, str):
        size = len(doc) if len(doc) * 4 <= limits.max_message_bytes else len(doc.encode("utf-8", "surrogatepass"))
    elif isinstance(doc, (bytes, bytearray)):
        size = len(doc)
    else:
        raise MessageError(f"<document>: expected JSON text, got {type(doc).__name__}")
    if size > limits.max_message_bytes:
        raise MessageError(f"<document>: {size} bytes, more than max_message_bytes={limits.max_message_bytes}")
    try:
        d = json.loads(doc, object_pairs_hook=_pairs)
    except json.JSONDecodeError as exc:
        raise MessageError(f"<document>: not valid JSON ({exc.msg} at char {exc.pos})") from None
    except RecursionError:
        raise MessageError(f"<document>: nested deeper than max_depth={limits.max_depth}") from None
    except ValueError as exc:  # e.g. an integer of more than sys.get_int_max_str_digits() digits, bad UTF-8
        raise MessageError(f"<document>: not valid JSON ({str(exc)[:120]})") from None
    if tree:
        check_tree(d, limits)
    return d


# ----------------------------------------------------------------------------- field checks
def _cap_entries(d: dict[str, Any], key: str, limits: Limits, what: str = "entries") -> None:
    """Refuse ``d[key]`` when it is a list of more than ``max_walk_length`` entries (before any parsing)."""
    v = d.get(key)
    if isinstance(v, list) and len(v) > limits.max_walk_length:
        raise MessageError(f"{key}: {len(v)} {what}, more than max_walk_length={limits.max_walk_length}")


def _req(d: dict[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise MessageError(f"{where}{key}: missing")
    return d[key]


def _num(v: Any, path: str, *, minimum: float | None = None, allow_inf: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MessageError(f"{path}: expected a number, got {_short(v)}")
    try:
        v = float(v)
    except OverflowError:
        raise MessageError(f"{path}: expected a finite number, got an integer of {v.bit_length()} bits") from None
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise MessageError(f"{path}: expected a finite number, got {v!r}")
    if minimum is not None and v < minimum:
        raise MessageError(f"{path}: must be >= {minimum}, got {v!r}")
    return v


def number(v: Any, path: str, *, minimum: float | None = None, positive: bool = False) -> float:
    """A finite number from a received document (``minimum``; ``positive``: also > 0), else a MessageError
    naming ``path``.  For nodes checking values inside free-form ``data`` (the schemas use it too): a
    bool, a string, NaN, an infinity or an integer too large for a float is refused, never raised
    as anything else."""
    x = _num(v, path, minimum=minimum)
    if positive and not x > 0:
        raise MessageError(f"{path}: must be > 0, got {x!r}")
    return x


def _short(v: Any) -> str:
    """repr for an error message, cut short (a hostile value may be megabytes long)."""
    r = repr(v) if not isinstance(v, int) or v.bit_length() < 200 else f"an integer of {v.bit_length()} bits"
    return r if len(r) <= 80 else r[:77] + "..."


def _int(v: Any, path: str, *, minimum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise MessageError(f"{path}: expected an integer, got {_short(v)}")
    if not -_INT_BOUND <= v < _INT_BOUND:
        raise MessageError(f"{path}: integer out of range (more than 64 bits)")
    if minimum is not None and v < minimum:
        raise MessageError(f"{path}: must be >= {minimum}, got {v!r}")
    return v


def _vid(v: Any, path: str) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, str)):
        raise MessageError(f"{path}: expected a vertex id (integer or string), got {_short(v)}")
    if isinstance(v, int) and not -_INT_BOUND <= v < _INT_BOUND:
        raise MessageError(f"{path}: integer out of range (more than 64 bits)")
    return v


def _str(v: Any, path: str) -> str:
    if not isinstance(v, str):
        raise MessageError(f"{path}: expected a string, got {_short(v)}")
    return v


def _list(v: Any, path: str, *, nonempty: bool = False) -> list:
    if not isinstance(v, list):
        raise MessageError(f"{path}: expected a list, got {type(v).__name__}")
    if nonempty and not v:
        raise MessageError(f"{path}: must not be empty")
    return v


def _dict(v: Any, path: str) -> dict:
    if not isinstance(v, dict):
        raise MessageError(f"{path}: expected an object, got {type(v).__name__}")
    return v


def _finite_or_none(x: float) -> float | None:
    """JSON has no infinity: unbounded values travel as null."""
    return None if x is None or (isinstance(x, float) and math.isinf(x)) else x


class Message:
    """Base: ``to_json``/``from_json`` with a type tag and schema version."""

    TYPE: ClassVar[str] = ""

    def body(self) -> dict[str, Any]:
        return asdict(self)  # type: ignore[call-overload]

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.TYPE, "schema_version": SCHEMA_VERSION, **self.body()}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(",", ":"), allow_nan=False)

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> Message:  # pragma: no cover
        raise NotImplementedError

    @classmethod
    def from_json(cls, doc: str | bytes | dict[str, Any], limits: Limits | None = None):
        """Parse and validate; raises MessageError naming the field, and nothing else."""
        limits = limits or DEFAULT_LIMITS
        if isinstance(doc, (str, bytes, bytearray)):
            doc = loads(doc, limits, tree=False)
        return cls.from_doc(doc, limits)

    @classmethod
    def sizes(cls, d: dict[str, Any], limits: Limits) -> None:
        """The message type's size limits, checked before anything walks the document (any shape)."""

    @classmethod
    def admit(cls, doc: Any, limits: Limits = DEFAULT_LIMITS) -> dict[str, Any]:
        """Type tag, schema version, the size limits, then :func:`check_tree`: everything but the fields."""
        d = _dict(doc, "<document>")
        t = d.get("type", cls.TYPE)
        if t != cls.TYPE:
            raise MessageError(f"type: expected {cls.TYPE!r}, got {_short(t)}")
        ver = d.get("schema_version")
        if ver != SCHEMA_VERSION:
            raise MessageError(f"schema_version: expected {SCHEMA_VERSION}, got {_short(ver)}")
        cls.sizes(d, limits)
        check_tree(d, limits)
        return d

    @classmethod
    def from_doc(cls, doc: Any, limits: Limits = DEFAULT_LIMITS, admitted: bool = False):
        """``from_json`` of a decoded document (``admitted``: :meth:`admit` has already passed)."""
        d = doc if admitted else cls.admit(doc, limits)
        try:
            return cls.parse(d, limits)
        except RecursionError:  # cannot happen after check_tree; kept so that nothing but MessageError leaves
            raise MessageError("<document>: nested too deeply") from None
