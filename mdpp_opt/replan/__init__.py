"""Re-planning while robots drive: events in, a new instance and plan out.

:func:`replan` is the library call (also ``mdpp_opt.replan``); :mod:`.command` is
``mdpp replan``. See the README's "Re-planning" and ``models/replan.md``.
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING, Any

from mdpp_opt._lazy import lazy_attributes

if TYPE_CHECKING:
    from mdpp_opt.replan.api import replan
    from mdpp_opt.replan.disk_cache import DiskCache, GeometryCache, MemoryCache
    from mdpp_opt.replan.events import Events, load_events

_SOURCES = {
    "replan": "mdpp_opt.replan.api",
    "DiskCache": "mdpp_opt.replan.disk_cache",
    "GeometryCache": "mdpp_opt.replan.disk_cache",
    "MemoryCache": "mdpp_opt.replan.disk_cache",
    "Events": "mdpp_opt.replan.events",
    "load_events": "mdpp_opt.replan.events",
}

__all__ = ["DiskCache", "Events", "GeometryCache", "MemoryCache", "load_events", "replan"]

__getattr__, __dir__ = lazy_attributes(__name__, _SOURCES, __all__)


class _CallablePackage(types.ModuleType):
    """This package, callable as :func:`replan`.

    ``mdpp_opt.replan`` is the public function; once a module of this package is imported,
    Python binds the package itself under that name on :mod:`mdpp_opt`, and a call must work
    the same then.
    """

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        from mdpp_opt.replan.api import replan as function

        return function(*args, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage
