"""The host link's small exception tree, extending the standard ones (as python-can's
``CanTimeoutError(CanError, TimeoutError)`` does).

Foreign errors (pyserial, python-can, OS) are re-raised as these with ``from``, so a caller
catches one family whatever the transport.
"""

from __future__ import annotations


class ArmLinkError(Exception):
    """Anything that went wrong talking to the arm's firmware."""


class ArmTimeoutError(ArmLinkError, TimeoutError):
    """No (matching) answer within the timeout, after all retries."""


class ArmProtocolError(ArmLinkError):
    """The other side answered something that breaks the protocol (wrong version, bad layout)."""


class ArmNack(ArmLinkError):
    """The firmware refused a command: ``error`` is the NACK code (int), ``error_name`` its
    schema name (``"WRONG_STATE"``...), ``detail`` the firmware's i32 detail, ``msg`` the name of
    the refused message."""

    def __init__(self, error: int, error_name: str, detail: int, msg: str) -> None:
        super().__init__(f"{msg} refused: {error_name} (code {error}, detail {detail})")
        self.error = error
        self.error_name = error_name
        self.detail = detail
        self.msg = msg


class ArmStateError(ArmLinkError):
    """A wait ended in a state the caller did not ask for (FAULT or ESTOP while moving)."""

    def __init__(self, message: str, status: object) -> None:
        super().__init__(message)
        self.status = status
