"""The host side: protocol, framing, transports, `ArmClient` and the `armctl` CLI.

``from hostlink import ArmClient`` works; the client is imported lazily so ``import hostlink``
stays cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hostlink.client import ArmClient

__all__ = ["ArmClient"]


def __getattr__(name: str) -> Any:
    if name == "ArmClient":
        from hostlink.client import ArmClient

        return ArmClient
    raise AttributeError(f"module 'hostlink' has no attribute {name!r}")
