"""Errors a person can cause, reported as one line and exit status 2 by the CLI."""

from __future__ import annotations

from collections.abc import Callable


class ConfigError(ValueError):
    """Bad input: a config, skeleton or argument value that cannot be used as given.

    field: the argument the error is about ("out", "member", "iteration", ...), or None
    when the message names its own source (a file and key). value: what was given for
    it, shown after its name (None: not shown). located: the message already names the
    file and line it is about (a task file's), so callers add no source. The message may
    name other arguments as ``{name}`` placeholders, listed in ``mentions``.
    ``str(error)`` names arguments as the library spells them (``member 12: ...``); the
    CLI spells them as its flags (``--member 12: ...``) with ``describe``.
    """

    def __init__(
        self,
        message: str,
        *,
        field: str | None = None,
        value: object = None,
        mentions: tuple = (),
        located: bool = False,
    ):
        super().__init__(message)
        self.message, self.field, self.value, self.mentions = message, field, value, tuple(mentions)
        self.located = located  # the message names its file and line: a caller adds no source of its own

    def describe(self, spell: Callable[[str], str] = str) -> str:
        """Returns the one-line message, each argument named as ``spell(name)``."""
        text = self.message.format(**{name: spell(name) for name in self.mentions}) if self.mentions else self.message
        if self.field is None:
            return text
        subject = spell(self.field) if self.value is None else f"{spell(self.field)} {self.value}"
        return f"{subject}: {text}"

    def __str__(self) -> str:
        return self.describe()
