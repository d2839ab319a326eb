"""Exceptions raised by the ``link`` package."""

from __future__ import annotations

from .dialect import MavResult, command_name

__all__ = ["CommandFailed", "CommandTimeout", "ConnectionClosed", "LinkError", "LinkTimeout"]


class LinkError(Exception):
    """Base class of every error raised by ``link``."""


class ConnectionClosed(LinkError):
    """The connection was closed while (or before) the operation ran."""


class LinkTimeout(LinkError, TimeoutError):
    """Something awaited from a vehicle or connection did not happen in time."""

    def __init__(self, subject: str, awaited: str, timeout_s: float) -> None:
        super().__init__(f"{subject}: timed out after {timeout_s:g} s waiting for {awaited}")
        self.subject = subject
        self.awaited = awaited
        self.timeout_s = timeout_s


class CommandTimeout(LinkTimeout):
    """No final COMMAND_ACK arrived, even after retransmissions."""

    def __init__(self, subject: str, command: int, attempts: int, timeout_s: float) -> None:
        plural = "s" if attempts != 1 else ""
        super().__init__(subject, f"COMMAND_ACK to {command_name(command)} ({attempts} attempt{plural})", timeout_s)
        self.command = command
        self.attempts = attempts


class CommandFailed(LinkError):
    """The vehicle answered a command with a result other than ACCEPTED."""

    def __init__(self, subject: str, command: int, result: MavResult) -> None:
        super().__init__(f"{subject}: {command_name(command)} failed with MAV_RESULT {result.name}")
        self.subject = subject
        self.command = command
        self.result = result
