"""Import rliable's ``library`` and ``metrics`` under pandas 3.

rliable 1.2 imports ``arch.bootstrap``; arch 7.2 decorates a method with pandas'
``deprecate_kwarg("type", "plot_type")``, the pandas < 3 signature, and pandas 3 made the
warning class the first positional argument, so ``import rliable.library`` fails with
``TypeError: deprecate_kwarg() missing 1 required positional argument``. While importing, we
give ``deprecate_kwarg`` the old calling convention (the warning class defaults to
``FutureWarning``) and restore it right after. Nothing else is changed; rliable and arch are
used as published.
"""

from __future__ import annotations

from typing import Any


def _import_rliable() -> tuple[Any, Any]:
    try:
        from rliable import library, metrics
    except TypeError:
        import pandas.util._decorators as decorators

        original = decorators.deprecate_kwarg

        def compatible(*args: Any, **kwargs: Any) -> Any:
            if args and isinstance(args[0], str):
                return original(FutureWarning, *args, **kwargs)
            return original(*args, **kwargs)

        decorators.deprecate_kwarg = compatible
        try:
            from rliable import library, metrics
        finally:
            decorators.deprecate_kwarg = original
    return library, metrics


library, metrics = _import_rliable()

__all__ = ["library", "metrics"]
