"""Hostile datagrams for fuzzing a server: what a careless or malicious client may send.

``datagrams(rng)`` yields an endless mix, seeded so that a failure can be replayed: random
bytes, valid commands mutated (a byte flipped, cut, repeated, a NUL inside), numbers no double
holds (``1e309``, 400 digits, ``nan``), nesting thousands deep, empty datagrams and ones at the
UDP maximum (65,507 bytes, rcssserver reads 8,192). Used by ``tests/test_fuzz.py`` (bounded)
and ``bench/fuzz.py`` (a million).
"""

from __future__ import annotations

import random
from collections.abc import Iterator

__all__ = ["datagrams", "COMMANDS"]

COMMANDS = (
    b"(dash 50)", b"(dash 50 30)", b"(dash (l 50 0) (r 40 10))", b"(turn 30)", b"(turn_neck -20)",
    b"(kick 80 -10)", b"(long_kick 50 0)", b"(catch 20)", b"(move -10 5)", b"(tackle 30 on)",
    b'(say "hello")', b"(say hello)", b"(change_view wide low)", b"(change_focus 5 10)",
    b"(pointto 10 20)", b"(pointto off)", b"(attentionto our 3)", b"(attentionto off)",
    b"(sense_body)", b"(score)", b"(clang (ver 7 8))", b"(ear (on our complete))",
    b"(synch_see)", b"(gaussian_see)", b"(compression 0)", b"(done)",
    b"(init TeamF (version 19))", b"(init TeamF (version 7) (goalie))", b"(reconnect TeamF 2)",
    b"(dispinit version 5)",
)  # fmt: skip
_NUMBERS = (b"1e309", b"-1e309", b"nan", b"inf", b"-inf", b"9" * 400, b"-" + b"9" * 310,
            b"0x1p1024", b"1e-400", b"-0", b"1e", b".", b"+", b"0x")  # fmt: skip


def _mutate(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 3)):
        op = rng.randrange(5)
        if op == 0 and b:
            b[rng.randrange(len(b))] = rng.randrange(256)
        elif op == 1 and b:
            del b[rng.randrange(len(b)) :]
        elif op == 2:
            b.insert(rng.randrange(len(b) + 1), 0)
        elif op == 3 and b:
            i = rng.randrange(len(b))
            b[i:i] = b[i : i + rng.randint(1, 8)] * rng.randint(1, 4)
        else:
            b.insert(rng.randrange(len(b) + 1), rng.choice(b"() \t\n\"\\"))
    return bytes(b)


def datagrams(rng: random.Random) -> Iterator[bytes]:
    """An endless mix of hostile datagrams (each at most 65,507 bytes)."""
    while True:
        kind = rng.randrange(10)
        if kind == 0:
            yield bytes(rng.randrange(256) for _ in range(rng.randint(0, 200)))
        elif kind in (1, 2, 3):
            yield _mutate(rng, b"".join(rng.choice(COMMANDS) for _ in range(rng.randint(1, 4))))
        elif kind in (4, 5):
            head = rng.choice([b"dash", b"turn", b"kick", b"move", b"turn_neck", b"catch",
                               b"tackle", b"change_focus", b"pointto", b"init T (version"])  # fmt: skip
            nums = b" ".join(rng.choice(_NUMBERS) for _ in range(rng.randint(1, 3)))
            yield b"(" + head + b" " + nums + b")" + (b"\0" if rng.random() < 0.5 else b"")
        elif kind == 6:
            depth = rng.choice([100, 1000, 9000])
            yield b"(" * depth + b"dash 1" + b")" * rng.choice([0, depth])
        elif kind == 7:
            yield rng.choice([b"", b"\0", b"\n", b"(", b")", b"()", b"(\0)"])
        elif kind == 8:
            size = rng.choice([8191, 8192, 8193, 65507])
            yield (b"(say " + b"a" * size)[:size]
        else:
            yield rng.choice(COMMANDS) + b"\0"
