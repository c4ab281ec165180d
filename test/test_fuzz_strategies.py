"""Hypothesis strategies shared by the fuzz tests: byte mutations of valid files and JSON/YAML tree mutations.

Why mutations of *valid* files: random bytes die at the first magic number, while a valid file with a few flipped,
dropped or repeated bytes (or a tree with one value swapped for another) reaches the deep fields where the
parsers' assumptions live. Every fuzz test uses :data:`FUZZ` settings: derandomized (the same examples on every
run, so CI cannot flake on a lucky draw), no example database, a per-example deadline far above a healthy
parse (a stuck parser fails instead of stalling the suite) and a bounded example count. ``ASV_FUZZ_SCALE=N``
multiplies every count for a longer campaign by hand (still deterministic for a given N).
"""

from __future__ import annotations

import copy
import json
import os
from collections.abc import Callable, Iterator
from datetime import timedelta
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

SCALE = max(1, int(os.environ.get("ASV_FUZZ_SCALE", "1")))


def fuzz_settings(max_examples: int) -> settings:
    """Deterministic, bounded settings for one surface (``max_examples`` times ``ASV_FUZZ_SCALE``)."""
    return settings(
        max_examples=max_examples * SCALE,
        derandomize=True,
        database=None,
        deadline=timedelta(seconds=120),  # a stuck parser fails; a loaded machine does not (42.6 s seen at load 34)
        print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much,
                               HealthCheck.function_scoped_fixture],
    )


# Bytes that parsers treat specially: string and number delimiters, varint continuation, sign and exponent marks.
INTERESTING = [0x00, 0x01, 0x7F, 0x80, 0xFF, 0xFE, 0x22, 0x2C, 0x2D, 0x2E, 0x30, 0x39, 0x3A, 0x5B, 0x5D, 0x7B, 0x7D,
               0x65, 0x0A, 0x09, 0x20, 0x5C]


@st.composite
def mutated_bytes(draw: st.DrawFn, seed: bytes, max_ops: int = 4, head: int = 512) -> bytes:
    """``seed`` after 1..max_ops byte flips, overwrites, insertions, deletions, duplications or a truncation.

    Positions favour the first ``head`` bytes (headers, IFDs, the start of JSON documents) half of the time.
    """
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, max_ops))):
        n = len(data)
        if n == 0:
            data += bytes(draw(st.lists(st.integers(0, 255), min_size=1, max_size=8)))
            continue
        pos = draw(st.one_of(st.integers(0, min(n, head) - 1), st.integers(0, n - 1)))
        op = draw(st.sampled_from(("flip", "set", "insert", "delete", "dup", "truncate")))
        if op == "flip":
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "set":
            data[pos] = draw(st.one_of(st.sampled_from(INTERESTING), st.integers(0, 255)))
        elif op == "insert":
            data[pos:pos] = bytes(draw(st.lists(st.one_of(st.sampled_from(INTERESTING), st.integers(0, 255)),
                                                min_size=1, max_size=16)))
        elif op == "delete":
            del data[pos:pos + draw(st.integers(1, 16))]
        elif op == "dup":
            chunk = data[pos:pos + draw(st.integers(1, 64))]
            data[pos:pos] = chunk * draw(st.integers(1, 4))
        else:
            del data[pos:]
    return bytes(data)


# JSON values an attacker (or a careless editor) can put in any slot: wrong types, huge or non-finite numbers,
# empty and nested containers, integers beyond float64 (10**400; a 4300+-digit one, which Python's parsers refuse to
# read, is a regression test of its own since json.dumps cannot write it either).
json_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70),
    st.sampled_from([10**400, -(10**400), 10**300, 2**63, -1, 0]),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
)
json_values = st.recursive(
    json_scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=8,
)


def tree_paths(doc: Any, prefix: tuple = ()) -> Iterator[tuple]:
    """Every path (tuple of keys / indices) into a JSON-like tree, the root included."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from tree_paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from tree_paths(v, (*prefix, i))


def _edit(doc: Any, path: tuple, fn: Callable[[Any, Any], None]) -> Any:
    if not path:
        return doc
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    fn(parent, path[-1])
    return doc


@st.composite
def mutated_tree(draw: st.DrawFn, seed: Any, max_ops: int = 3, values: st.SearchStrategy = json_values) -> Any:
    """A deep copy of ``seed`` with 1..max_ops subtrees replaced by, or deleted for, arbitrary values."""
    doc = copy.deepcopy(seed)
    for _ in range(draw(st.integers(1, max_ops))):
        paths = list(tree_paths(doc))
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(("replace", "delete", "add")))
        if not path:
            if op == "replace":
                doc = draw(values)
            continue
        if op == "replace":
            new = draw(values)
            doc = _edit(doc, path, lambda parent, key, new=new: parent.__setitem__(key, new))
        elif op == "delete":
            doc = _edit(doc, path, lambda parent, key: parent.__delitem__(key))
        else:
            extra_key, extra = draw(st.text(max_size=6)), draw(values)

            def add(parent: Any, key: Any, extra_key: str = extra_key, extra: Any = extra) -> None:
                if isinstance(parent[key], dict):
                    parent[key][extra_key] = extra
                elif isinstance(parent[key], list):
                    parent[key].append(extra)
                else:
                    parent[key] = [parent[key], extra]

            doc = _edit(doc, path, add)
    return doc


def json_text(doc: Any) -> bytes:
    """``doc`` as the JSON a file would hold (NaN / Infinity written as Python's json module writes them)."""
    return json.dumps(doc).encode()
