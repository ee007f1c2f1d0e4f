"""Exceptions of the bench package."""

from __future__ import annotations


class BenchError(Exception):
    """Base of every error the bench raises on purpose."""


class ConfigError(BenchError, ValueError):
    """A scenario, sweep or ``--set`` value is invalid; the message names the key."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        # One line, whatever the input held (a key or value with a line break is shown escaped).
        text = f"{key}: {message}".replace("\r", "\\r").replace("\n", "\\n")
        super().__init__(text)


class ScenarioNotFound(ConfigError):
    """The scenario name is neither built in nor a readable TOML file."""

    def __init__(self, name: str, known: list[str]) -> None:
        super().__init__("scenario", f"unknown scenario {name!r}; built-in: {', '.join(known)} "
                                     "(or give the path of a .toml file)")


class RunAborted(BenchError):
    """A run was stopped by an interlock or divergence check; results are still written."""
