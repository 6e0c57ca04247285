"""The controller contract, re-exported where plugin authors found it before.

It lives in :mod:`swarmkit.core.controller`.
"""

from __future__ import annotations

from swarmkit.core.controller import Controller

__all__ = ["Controller"]
