"""The one error hierarchy of the driver interface.

Every backend translates its library's errors into these at the edge
(``raise ... from err``), so that callers never catch a pyserial or pymodbus
exception. Each error carries the axis it concerns and the raw reply, where
one exists, so that a fault report can quote what the controller said.
"""

from __future__ import annotations


class HeadError(Exception):
    """Base of every error raised through the driver interface."""

    def __init__(self, message: str, *, axis: str | None = None, raw: bytes | None = None,
                 code: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.axis = axis
        self.raw = raw
        self.code = code

    def __str__(self) -> str:
        parts = [self.message]
        if self.axis is not None and self.axis not in self.message:
            parts.append(f"axis={self.axis}")
        if self.code is not None:
            parts.append(f"code={self.code:03d}")
        if self.raw is not None:
            parts.append(f"raw={self.raw!r}")
        return parts[0] if len(parts) == 1 else f"{parts[0]} ({', '.join(parts[1:])})"


class NotConfiguredError(HeadError):
    """The device or axis is not configured, or not in a state that allows the call
    (e.g. motion before ``activate()``, a move before homing)."""


class NotAvailableError(HeadError):
    """The device cannot be reached: port missing or gone, backend library missing."""


class HeadTimeoutError(HeadError):
    """The device did not answer within the configured timeout."""


class ProtocolError(HeadError):
    """The device answered something that does not fit the protocol, or refused a command."""


class LimitError(HeadError):
    """A command lies outside a soft limit (or is not a finite number). Nothing was sent."""


class FaultError(HeadError):
    """The device reports a fault: following error, amplifier off, alarm, limit switch."""


# What the controller says cannot be trusted: three ways, each a ProtocolError (what came
# back does not fit what was asked), told apart so that a fault report names its cause.
class StaleReplyError(ProtocolError):
    """A well-formed reply that does not fit its request (the wrong number or form of
    answers, or the controller's identity answered wrong): it belongs to another request,
    as when the controller or the line lags an exchange behind."""


class RefusedQueryError(ProtocolError):
    """The controller refused a pure query that the driver formed itself (a state read,
    its identification). A command may be refused for the controller's own reasons; a
    query never is: a killed, unactivated or confused controller. ``refusal`` is the
    controller's code and its meaning, e.g. "ERR013 motor not activated"."""

    def __init__(self, message: str, *, refusal: str, axis: str | None = None,
                 raw: bytes | None = None, code: int | None = None) -> None:
        super().__init__(message, axis=axis, raw=raw, code=code)
        self.refusal = refusal


class ImplausibleStateError(ProtocolError):
    """A state read back that cannot be true of the mechanics: a position far beyond the
    axis's travel, or a jump faster than the axis can move. The state is not used."""


def is_link_error(err: BaseException) -> bool:
    """Whether ``err`` means that what the controller says cannot be trusted — the line
    failed (gone, silent, garbled after the driver's retries), a reply belongs to another
    request, the controller refuses a pure query, or it reports an impossible state —
    rather than the controller refusing one command for its own reasons. Each calls for
    the same recovery: axes stopped, the link reopened, checked, the head re-homed."""
    if isinstance(err, (NotAvailableError, HeadTimeoutError, RefusedQueryError)):
        return True
    return isinstance(err, ProtocolError) and err.code is None
