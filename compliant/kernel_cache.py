"""Numba's on-disk cache for compliant's kernels, made stale by a change in *any* kernel.

Numba (0.61–0.69) keys a function's cached machine code on the SHA-256 of the one source file
that defines it. A compiled function that calls a compiled function of another module
(`policies/stiffness_kernel` inlines `control/law_kernel`, which calls `linalg_kernel`) is
therefore reloaded from the cache after that other module changed — with the old code inside.
On a checkout that had compiled the kernels once, a change of the law's parameter layout left
the §2.4 skill's compiled tick computing torques 0.3 % off the law it claims to be (found when
the rotational targets were added to `law_kernel`; a fresh install never meets it, every file
there being new). Importing this module, which every ``*_kernel.py`` does before it defines a
kernel, makes the stamp of each of compliant's cached kernels the hash of all of them
(:func:`kernel_stamp`), so that any kernel's change recompiles every kernel once.

Only functions defined in compliant's own files are affected: Numba's locators (where the cache
lives: ``NUMBA_CACHE_DIR``, the source tree's ``__pycache__``, the user-wide cache) are kept, in
Numba's own order; each is given this stamp for compliant's files and declines every other file,
which the original locators then serve as before.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

from numba.core import caching

#: The package folder: the kernels of every layer live below it.
PACKAGE = Path(__file__).resolve().parent


def kernel_files(root: Path = PACKAGE) -> list[Path]:
    """The files whose code compiled kernels may inline: every ``*_kernel.py`` below
    ``root``, and this module (sorted by their path relative to ``root``)."""
    files = set(root.rglob("*_kernel.py"))
    if root == PACKAGE:
        files.add(Path(__file__).resolve())
    return sorted(files, key=lambda p: p.relative_to(root).as_posix())


def kernel_stamp(files: list[Path], root: Path = PACKAGE) -> str:
    """SHA-256 (hex) over the relative paths and bytes of ``files``: changes when any of them
    changes, is added or removed."""
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


@functools.lru_cache(maxsize=8)
def _stamp_for(signature: tuple) -> str:
    # keyed by every file's (path, mtime, size): hashed once a process, again after an edit
    return kernel_stamp([Path(entry[0]) for entry in signature])


def current_stamp() -> str:
    """:func:`kernel_stamp` of today's :func:`kernel_files`."""
    signature = []
    for path in kernel_files():
        st = os.stat(path)
        signature.append((str(path), st.st_mtime_ns, st.st_size))
    return _stamp_for(tuple(signature))


def _is_ours(py_file) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(PACKAGE)
    except (OSError, TypeError, ValueError):
        return False


def _kernel_locator(base: type) -> type:
    """``base`` (a Numba cache locator) for compliant's files only, with :func:`current_stamp`."""

    class KernelLocator(base):
        def get_source_stamp(self):
            return current_stamp()

        @classmethod
        def from_function(cls, py_func, py_file):
            if not _is_ours(py_file):
                return None
            return super().from_function(py_func, py_file)

    KernelLocator.__name__ = KernelLocator.__qualname__ = f"Kernel{base.__name__}"
    return KernelLocator


def _register() -> tuple[type, ...]:
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # renamed in Numba 0.59
    classes = impl._locator_classes
    ours = tuple(c for c in classes if getattr(c, "_compliant_kernels", False))
    if ours:  # imported twice (e.g. under another name): already in place
        return ours
    made = []
    for base in [c for c in classes if issubclass(c, caching._SourceFileBackedLocatorMixin)]:
        locator = _kernel_locator(base)
        locator._compliant_kernels = True
        made.append(locator)
    # ours first, in Numba's order: each declines what is not compliant's, and the originals
    # after them serve every other file as before
    classes[:0] = made
    return tuple(made)


#: The locators registered in front of Numba's own (one per source-file-backed locator).
LOCATORS = _register()
