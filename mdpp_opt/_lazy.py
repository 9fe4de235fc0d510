"""Package attributes imported on first use (PEP 562), for the packages' ``__init__``.

Every ``mdpp`` command is a new process: a package whose ``__init__`` imported its public names
eagerly would make ``mdpp --help`` load numpy, shapely, OR-Tools and numba before a single
argument is read.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable


def lazy_attributes(
    package: str, sources: dict[str, str], public: Iterable[str]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of ``package``.

    Parameters
    ----------
    package
        The package's ``__name__``.
    sources
        Each public name and the module that defines it (imported on first access, then the
        name is bound on the package so the next access is a plain attribute).
    public
        The package's ``__all__``.
    """
    namespace = sys.modules[package].__dict__
    listed = tuple(public)

    def __getattr__(name: str) -> object:  # noqa: N807 - the module hook's own name
        try:
            source = sources[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(source), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:  # noqa: N807
        return sorted({*namespace, *listed})

    return __getattr__, __dir__
