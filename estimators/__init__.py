"""State and parameter estimators for spinning spacecraft (``spinaxis.estimators``).

Filled by later issues; the spinaxis core never imports from here.
"""

__all__: list[str] = []
