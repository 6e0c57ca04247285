"""The framework's core: the contracts plugins implement and the simulation that runs them.

Contracts (``world``, ``sensor``, ``reward``, ``dynamics``, ``reset``, ``controller``), the
registries, parameters and errors, the batched ``simulation`` with its episode rules and
reward manager, and the faces libraries see (``env`` for SB3, ``adapters``). It imports no
plugin package and no application.
"""
