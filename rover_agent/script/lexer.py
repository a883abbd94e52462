"""The tokenizer: script text to tokens with 1-based line and column.

A word is a maximal run of characters other than whitespace, braces and `#`; it is then
classified, so that `1m` is one bad token (reported as such) rather than a number and a word.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum


class Kind(Enum):
    WORD = "word"
    NUMBER = "number"
    LBRACE = "'{'"
    RBRACE = "'}'"
    NEWLINE = "end of line"
    EOF = "end of script"
    BAD = "bad"


@dataclass(frozen=True)
class Token:
    kind: Kind
    text: str
    line: int
    column: int

    @property
    def shown(self) -> str:
        """The text as quoted in a message, cut short if long."""
        return self.text if len(self.text) <= 40 else self.text[:40] + "…"

    @property
    def end_column(self) -> int:
        """The column just after the token."""
        return self.column + len(self.text)


NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
INTEGER = re.compile(r"[+-]?[0-9]+")
WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*")
_SEPARATORS = frozenset("{}#")


def source_lines(text: str) -> list[str]:
    """The lines as an editor numbers them (\\n, \\r\\n or \\r ends a line)."""
    return text.replace("\r\n", "\n").replace("\r", "\n").split("\n")


def tokenize(text: str) -> list[Token]:
    """Tokens of every line, a NEWLINE after each line, and one EOF."""
    tokens: list[Token] = []
    lines = source_lines(text)
    for number, line in enumerate(lines, start=1):
        tokens.extend(_line_tokens(line, number))
        tokens.append(Token(Kind.NEWLINE, "", number, len(line) + 1))
    tokens.append(Token(Kind.EOF, "", len(lines), len(lines[-1]) + 1))
    return tokens


def _line_tokens(line: str, number: int) -> list[Token]:
    tokens: list[Token] = []
    i = 0
    while i < len(line):
        char = line[i]
        if char.isspace():
            i += 1
        elif char == "#":
            break
        elif char in "{}":
            kind = Kind.LBRACE if char == "{" else Kind.RBRACE
            tokens.append(Token(kind, char, number, i + 1))
            i += 1
        else:
            start = i
            while i < len(line) and not line[i].isspace() and line[i] not in _SEPARATORS:
                i += 1
            word = line[start:i]
            tokens.append(Token(_classify(word), word, number, start + 1))
    return tokens


def _classify(word: str) -> Kind:
    if NUMBER.fullmatch(word):
        return Kind.NUMBER
    if WORD.fullmatch(word):
        return Kind.WORD
    return Kind.BAD
