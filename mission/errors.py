"""The exception that bad scenario input raises."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario is invalid: names the source, the field path and what was wrong."""

    def __init__(self, field: str, message: str, source: str | None = None, more: int = 0) -> None:
        self.field = field
        self.message = message
        self.source = source
        self.more = more
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = f"{self.source}: " if self.source else ""
        extra = f" (and {self.more} more error{'s' if self.more > 1 else ''})" if self.more else ""
        return f"{where}{self.field}: {self.message}{extra}"

    def with_source(self, source: str) -> "ScenarioError":
        return ScenarioError(self.field, self.message, source=source, more=self.more)
