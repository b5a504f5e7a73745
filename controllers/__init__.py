"""Controllers for spinning spacecraft (``spinaxis.controllers``).

Filled by later issues; the spinaxis core never imports from here.
"""

__all__: list[str] = []
