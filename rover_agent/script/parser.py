"""The hand-written parser: tokens to a `Program`, collecting every error it finds.

Grammar (one statement a line; `{` and `}` also end a statement, so a block may be written
`repeat 4 { forward 1 }` or with its braces on their own lines)::

    block     := { NEWLINE | statement }
    statement := operation args end | "repeat" INTEGER NEWLINE* "{" block "}" end
    end       := NEWLINE | EOF | before "}"

On an error the parser records a `ScriptIssue` and resumes at the next line; a `{` on a line
in error still opens a block, so that its `}` does not cause a second, spurious error.
"""

from __future__ import annotations

import math

from rover_agent.script.errors import ScriptError, ScriptIssue
from rover_agent.script.lexer import INTEGER, Kind, Token, source_lines, tokenize
from rover_agent.script.limits import ScriptLimits
from rover_agent.script.operations import (
    ARGS,
    EXAMPLES,
    KEYWORDS,
    Arg,
    number_hint,
    suggest,
)
from rover_agent.script.program import (
    CLASSES,
    Capture,
    Operation,
    Program,
    Repeat,
    Statement,
    statement_size,
)

_ENDS = (Kind.NEWLINE, Kind.EOF, Kind.LBRACE, Kind.RBRACE)


def parse_script(text: str, limits: ScriptLimits | None = None) -> Program:
    """Parse a script; raise `ScriptError` listing every problem (1-based line and column)."""
    limits = limits or ScriptLimits()
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > limits.max_bytes:
        message = f"script is {size} bytes long; the limit is {limits.max_bytes}"
        raise ScriptError([ScriptIssue(1, 1, message)])
    line_count = len(source_lines(text))
    if line_count > limits.max_lines:
        message = f"script has {line_count} lines; the limit is {limits.max_lines}"
        raise ScriptError([ScriptIssue(limits.max_lines + 1, 1, message)])
    parser = _Parser(tokenize(text), limits)
    try:
        body = tuple(parser.block(0, None))
        parser.check_expansion(body)
    except _TooManyIssues:
        raise ScriptError(parser.issues) from None
    if not body and not parser.issues:
        parser.issues.append(ScriptIssue(1, 1, "the script has no operations"))
    if parser.issues:
        raise ScriptError(parser.issues)
    return Program(body, source=text)


def unknown_message(token: Token) -> str:
    """What to say about a token where an operation was expected."""
    if token.kind is Kind.NUMBER:
        return f"expected an operation, found the number '{token.shown}'"
    nearest = suggest(token.text)
    hint = f"; did you mean '{nearest}'?" if nearest else f"; operations: {', '.join(KEYWORDS)}"
    if token.text.lower() == "right":
        hint += " (left is positive: 'turn -90' turns right)"
    return f"unknown operation '{token.shown}'{hint}"


class _TooManyIssues(Exception):
    """Raised to stop parsing once `limits.max_issues` errors have been found."""


class _Parser:
    def __init__(self, tokens: list[Token], limits: ScriptLimits) -> None:
        self.tokens = tokens
        self.pos = 0
        self.limits = limits
        self.issues: list[ScriptIssue] = []

    def peek(self) -> Token:
        return self.tokens[self.pos]

    def take(self) -> Token:
        token = self.tokens[self.pos]
        if token.kind is not Kind.EOF:
            self.pos += 1
        return token

    def error(self, line: int, column: int, message: str) -> None:
        if len(self.issues) >= self.limits.max_issues:
            stop = f"too many errors; stopped after {self.limits.max_issues}"
            self.issues.append(ScriptIssue(line, column, stop))
            raise _TooManyIssues
        self.issues.append(ScriptIssue(line, column, message))

    def nested(self, depth: int, opener: Token) -> list[Statement]:
        """The block `opener` opens at `depth`. Past the nesting limit (an error already
        reported) it is skipped without recursion, so deep braces cannot exhaust the stack."""
        if depth <= self.limits.max_nesting:
            return self.block(depth, opener)
        balance = 1
        while balance:
            token = self.take()
            if token.kind is Kind.EOF:
                self.error(opener.line, opener.column, "this '{' is never closed by a '}'")
                return []
            balance += {Kind.LBRACE: 1, Kind.RBRACE: -1}.get(token.kind, 0)
        self.expect_end("'}'")
        return []

    def block(self, depth: int, opener: Token | None) -> list[Statement]:
        """Statements up to the `}` closing `opener` (or the end, when opener is None)."""
        statements: list[Statement] = []
        while True:
            token = self.peek()
            if token.kind is Kind.NEWLINE:
                self.take()
            elif token.kind is Kind.EOF:
                if opener is not None:
                    self.error(opener.line, opener.column, "this '{' is never closed by a '}'")
                return statements
            elif token.kind is Kind.RBRACE:
                self.take()
                if opener is not None:
                    self.expect_end("'}'")
                    return statements
                self.error(token.line, token.column, "'}' without a matching '{'")
            else:
                statement = self.statement(depth)
                if statement is not None:
                    statements.append(statement)

    def statement(self, depth: int) -> Statement | None:
        token = self.take()
        if token.kind is Kind.LBRACE:
            self.error(token.line, token.column, "'{' must follow 'repeat N'")
            self.nested(depth + 1, token)
            return None
        name = token.text.lower()
        if token.kind is not Kind.WORD or (name not in CLASSES and name != "repeat"):
            self.error(token.line, token.column, unknown_message(token))
            self.skip_line(depth)
            return None
        args = self.args()
        if name == "repeat":
            return self.repeat(token, args, depth)
        operation = self.operation(token, name, args)
        if self.peek().kind is Kind.LBRACE:
            brace = self.take()
            self.error(brace.line, brace.column, f"'{{' must follow 'repeat N', not '{name}'")
            self.nested(depth + 1, brace)
            return None
        return operation

    def args(self) -> list[Token]:
        args: list[Token] = []
        while self.peek().kind not in _ENDS:
            args.append(self.take())
        return args

    def skip_line(self, depth: int) -> None:
        """Drop the rest of a line in error; a `{` on it still opens (and closes) a block."""
        while self.peek().kind not in (Kind.NEWLINE, Kind.EOF, Kind.RBRACE):
            token = self.take()
            if token.kind is Kind.LBRACE:
                self.nested(depth + 1, token)
                return

    def expect_end(self, after: str) -> None:
        """Report anything after `after` on its line; the caller's block goes on to parse it
        (skipping it here could recurse once per block on a long line)."""
        token = self.peek()
        if token.kind not in (Kind.NEWLINE, Kind.EOF, Kind.RBRACE):
            self.error(
                token.line,
                token.column,
                f"expected end of line after {after}, found '{token.shown}'",
            )

    def arity(self, keyword: Token, name: str, args: list[Token], wanted: int) -> bool:
        if len(args) > wanted:
            extra = args[wanted]
            count = {0: "no argument", 1: "1 argument"}.get(wanted, f"{wanted} arguments")
            message = f"'{name}' takes {count}; unexpected '{extra.shown}'"
            if extra.text.lower() in KEYWORDS:
                message += f" (one operation a line: put '{extra.shown}' on a line of its own)"
            self.error(extra.line, extra.column, message)
            return False
        if len(args) < wanted:
            at = args[-1] if args else keyword
            what = ARGS[name][len(args)].what
            example = EXAMPLES.get(name, name)
            self.error(at.line, at.end_column, f"'{name}' needs {what}, e.g. '{example}'")
            return False
        return True

    def number(self, token: Token, name: str, arg: Arg) -> float | None:
        if token.kind is Kind.WORD and token.text.lower() in ("nan", "inf", "infinity"):
            self.error(
                token.line, token.column, f"'{token.shown}' is refused: {arg.what} must be finite"
            )
            return None
        if token.kind is not Kind.NUMBER:
            found = f"expected {arg.what} (a number), found '{token.shown}'"
            self.error(token.line, token.column, found + number_hint(token.text))
            return None
        value = float(token.text)
        if not math.isfinite(value):
            self.error(token.line, token.column, f"'{token.shown}' is too large for {arg.what}")
            return None
        problem = arg.check(value, self.limits)
        if problem is not None:
            self.error(token.line, token.column, f"{name}: {problem}")
            return None
        return value

    def operation(self, keyword: Token, name: str, args: list[Token]) -> Operation | None:
        where = {"line": keyword.line, "column": keyword.column}
        if name == "capture":
            if not self.arity(keyword, name, args, min(len(args), 1)):
                return None
            if not args:
                return Capture(None, **where)
            camera = args[0]
            if camera.kind is not Kind.WORD:
                self.error(
                    camera.line, camera.column, f"expected a camera name, found '{camera.shown}'"
                )
                return None
            if len(camera.text) > self.limits.max_camera_name:
                limit = self.limits.max_camera_name
                self.error(
                    camera.line, camera.column, f"camera name longer than {limit} characters"
                )
                return None
            return Capture(camera.text, **where)
        specs = ARGS[name]
        if not self.arity(keyword, name, args, len(specs)):
            return None
        values = [self.number(token, name, spec) for token, spec in zip(args, specs, strict=True)]
        if any(value is None for value in values):
            return None
        operation: Operation = CLASSES[name](*values, **where)
        return operation

    def repeat(self, keyword: Token, args: list[Token], depth: int) -> Repeat | None:
        count = self.repeat_count(keyword, args)
        while self.peek().kind is Kind.NEWLINE:
            self.take()
        if self.peek().kind is not Kind.LBRACE:
            at = args[-1] if args else keyword
            self.error(at.line, at.end_column, "expected '{' after 'repeat N'")
            return None
        brace = self.take()
        if depth + 1 > self.limits.max_nesting:
            limit = self.limits.max_nesting
            self.error(
                keyword.line, keyword.column, f"repeat nested too deep: at most {limit} levels"
            )
            count = None
        body = tuple(self.nested(depth + 1, brace))
        if count is None:
            return None
        return Repeat(count, body, line=keyword.line, column=keyword.column)

    def repeat_count(self, keyword: Token, args: list[Token]) -> int | None:
        if not args:
            at = keyword.end_column
            self.error(keyword.line, at, "'repeat' needs a count, e.g. 'repeat 4 { ... }'")
            return None
        if len(args) > 1:
            extra = args[1]
            self.error(
                extra.line, extra.column, f"'repeat' takes 1 argument; unexpected '{extra.shown}'"
            )
            return None
        token = args[0]
        if not INTEGER.fullmatch(token.text):
            self.error(
                token.line,
                token.column,
                f"repeat count must be a whole number, found '{token.shown}'",
            )
            return None
        # int() of thousands of digits is refused by Python itself: check the size first
        count = int(token.text) if len(token.text) <= 20 else None
        if count is None or not 0 <= count <= self.limits.max_repeat:
            limit = self.limits.max_repeat
            self.error(
                token.line,
                token.column,
                f"repeat count must be within 0..{limit}, got {token.shown}",
            )
            return None
        return count

    def check_expansion(self, body: tuple[Statement, ...]) -> None:
        """Refuse a script whose repeats unroll to more than `limits.max_steps` steps."""
        total = 0
        for statement in body:
            size = statement_size(statement)
            total += size
            if total > self.limits.max_steps:
                alone = (
                    f" (this repeat alone makes {size})" if isinstance(statement, Repeat) else ""
                )
                message = f"script expands to more than {self.limits.max_steps} steps{alone}"
                self.error(statement.line, statement.column, message)
                return
