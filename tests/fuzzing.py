"""Seeded byte-level mutations for the readers' fuzz tests (a helper, not a test file)."""
import numpy as np


def mutate_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    """One mutated copy: a truncation, or 1-19 flipped bits, inserted, deleted or junk-run bytes."""
    b = bytearray(data)
    op = int(rng.integers(5))
    if op == 0:
        return bytes(b[: int(rng.integers(len(b) + 1))])
    for _ in range(int(rng.integers(1, 20))):
        i = int(rng.integers(len(b)))
        if op == 1:
            b[i] ^= 1 << int(rng.integers(8))
        elif op == 2:
            b.insert(i, int(rng.integers(256)))
        elif op == 3:
            del b[i]
        else:
            b[i:i] = bytes(rng.integers(0, 256, int(rng.integers(1, 40)), dtype=np.uint8))
    return bytes(b)
