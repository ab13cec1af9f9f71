"""Edits of a text file that a fuzz test applies to a valid recording: the BVH reader's and the
``demo`` command's fuzz tests share them."""

from __future__ import annotations

from hypothesis import strategies as st

OPERATIONS = ("delete", "insert", "replace_word", "drop_line", "dup_line")


def edits(tokens, operations=OPERATIONS, max_size: int = 4, where: int = 10_000):
    """A strategy of 1 to ``max_size`` edits ``(operation, position, token)``."""
    return st.lists(
        st.tuples(st.sampled_from(operations), st.integers(0, where), st.sampled_from(tokens)),
        min_size=1, max_size=max_size,
    )  # fmt: skip


def mutate(text: str, edits) -> str:
    """``text`` with ``edits`` applied in turn; a position wraps around the text's length."""
    for op, where, token in edits:
        if op == "delete":
            i = where % len(text) if text else 0
            text = text[:i] + text[i + 1 :]
        elif op == "insert":
            i = where % (len(text) + 1)
            text = text[:i] + token + text[i:]
        elif op == "replace_word":
            words = text.split(" ")
            words[where % len(words)] = token
            text = " ".join(words)
        else:
            lines = text.split("\n")
            i = where % len(lines)
            lines = lines[:i] + lines[i + 1 :] if op == "drop_line" else lines[: i + 1] + lines[i:]
            text = "\n".join(lines)
    return text
