"""The reset strategy contract, re-exported where plugin authors found it before.

It lives in :mod:`swarmkit.core.reset`.
"""

from __future__ import annotations

from swarmkit.core.reset import ResetStrategy

__all__ = ["ResetStrategy"]
