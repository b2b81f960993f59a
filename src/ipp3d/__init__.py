"""ipp3d: adaptive informative path planning over dynamic graphs in unknown 3D worlds."""

import sys

__version__ = "0.1.0"


class _NumbaCacheHook:
    """Sets up numba's kernel cache folder (:mod:`ipp3d._jit_cache`) just before numba loads.

    numba fixes a kernel's cache folder when the kernel is decorated, and every kernel
    module imports numba before it decorates, so importing ``ipp3d`` itself does no work.
    The finder stays in ``sys.meta_path`` (removing one while the import system walks the
    finders would skip the next) and never finds a module itself.
    """

    def find_spec(self, name: str, path: object = None, target: object = None) -> None:
        """On the lookup of ``numba``, set its cache folder up; leave the finding to others."""
        if name == "numba":
            from ipp3d._jit_cache import ensure_configured

            ensure_configured()


if "numba" in sys.modules:  # loaded before ipp3d: set the folder before any kernel exists
    from ipp3d._jit_cache import ensure_configured

    ensure_configured()
else:
    sys.meta_path.insert(0, _NumbaCacheHook())
