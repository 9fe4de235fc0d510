"""Where numba caches the package's compiled kernels; imported by every kernel module before
its first ``@njit(cache=True)``, which refuses to decorate when it has nowhere to cache.

numba caches beside the source (``__pycache__``) and, where that is read-only (a site-packages
install), in the per-user cache directory; when neither can be written (a read-only home in a
container) this module points it at a per-user folder under the temporary directory.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from numba.core import config as numba_config

PACKAGE = Path(__file__).parent

KERNEL_FOLDERS = (
    PACKAGE / "geometry",
    PACKAGE / "ordering" / "search",
    PACKAGE / "ordering" / "sparse",
    PACKAGE / "ordering" / "fleet",
)
"""The folders of the modules that compile with ``cache=True``."""


def _writable(directory: Path) -> bool:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=directory).close()
    except OSError:
        return False
    return True


def cache_location() -> None:
    """Make sure numba has somewhere to cache the compiled kernel.

    numba caches beside the source (``__pycache__``) and, when the package directory is
    read-only (a site-packages install), in the per-user cache directory
    (``~/.cache/numba``); when neither can be written (a read-only home in a container) it
    refuses ``cache=True`` at import. Then the cache goes to a per-user folder under the
    temporary directory instead. A ``NUMBA_CACHE_DIR`` the user set is left alone.
    """
    if numba_config.CACHE_DIR:
        return
    if all(_writable(folder / "__pycache__") for folder in KERNEL_FOLDERS):
        return
    home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    if _writable(Path(home) / "numba"):
        return
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    fallback = Path(tempfile.gettempdir()) / f"mdpp-opt-numba-{uid}"
    if _writable(fallback):
        numba_config.CACHE_DIR = str(fallback)


cache_location()
