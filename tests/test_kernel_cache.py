"""The on-disk cache of the compiled kernels goes stale when any kernel changes.

Numba stamps a cached function with its own file's hash only; a kernel that inlines another
module's kernel kept the old code after that module changed (the §2.4 tick 0.3 % off its law).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from numba.core import caching

from compliant import kernel_cache

ROOT = kernel_cache.PACKAGE


#: A kernel cached on disk: ``@njit(..., cache=True, ...)`` (or ``@numba.jit``), its
#: arguments up to the ``def`` they decorate.
DECORATOR = re.compile(r"^@(?:numba\.)?n?jit\((?:(?!^def ).)*?cache=True", re.M | re.S)


def _plain(x):
    return x


def test_every_module_with_cached_kernels_imports_the_cache_rule_before_them():
    missing = []
    for path in ROOT.rglob("*.py"):
        source = path.read_text()
        kernel = DECORATOR.search(source)
        if kernel is None:
            continue
        first_kernel = kernel.start()
        match = re.search(r"^from compliant import kernel_cache\b", source, re.M)
        if match is None or match.start() > first_kernel:
            missing.append(path.relative_to(ROOT).as_posix())
    assert not missing, f"cached kernels without compliant.kernel_cache imported first: {missing}"


def test_every_cached_module_is_one_the_stamp_covers():
    covered = {p.relative_to(ROOT).as_posix() for p in kernel_cache.kernel_files()}
    cached = {
        p.relative_to(ROOT).as_posix()
        for p in ROOT.rglob("*.py")
        if DECORATOR.search(p.read_text())
    }
    assert cached <= covered, f"cached kernels outside the stamp: {sorted(cached - covered)}"


def test_a_compiled_kernel_is_stamped_with_every_kernels_hash():
    from compliant.policies import stiffness_kernel

    locator = stiffness_kernel.impedance_tick._cache._impl._locator
    assert isinstance(locator, kernel_cache.LOCATORS)
    assert locator.get_source_stamp() == kernel_cache.kernel_stamp(kernel_cache.kernel_files())


def _copy_kernels(tmp_path: Path) -> Path:
    root = tmp_path / "compliant"
    for path in kernel_cache.kernel_files():
        target = root / path.relative_to(ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
    return root


def test_the_stamp_changes_when_a_kernel_the_tick_inlines_changes(tmp_path):
    root = _copy_kernels(tmp_path)
    before = kernel_cache.kernel_stamp(kernel_cache.kernel_files(root), root)
    law = root / "control" / "law_kernel.py"
    law.write_text(law.read_text() + "\n# one parameter moved\n")
    after = kernel_cache.kernel_stamp(kernel_cache.kernel_files(root), root)
    assert before != after
    # Numba's own stamp of the tick's file does not see it: the reason for the rule
    tick = root / "policies" / "stiffness_kernel.py"
    own = caching.InTreeCacheLocator(_plain, str(tick)).get_source_stamp()
    law.write_text(law.read_text() + "\n# and another\n")
    assert caching.InTreeCacheLocator(_plain, str(tick)).get_source_stamp() == own


def test_the_stamp_changes_when_a_kernel_is_added_or_removed(tmp_path):
    root = _copy_kernels(tmp_path)
    stamp = kernel_cache.kernel_stamp(kernel_cache.kernel_files(root), root)
    (root / "new_kernel.py").write_text("")
    assert kernel_cache.kernel_stamp(kernel_cache.kernel_files(root), root) != stamp
    (root / "new_kernel.py").unlink()
    (root / "sim" / "arm_kernel.py").unlink()
    assert kernel_cache.kernel_stamp(kernel_cache.kernel_files(root), root) != stamp


def test_functions_outside_the_package_keep_numbas_own_locators(tmp_path):
    other = tmp_path / "user_code.py"
    other.write_text("def f(x):\n    return x\n")
    for locator in kernel_cache.LOCATORS:
        assert locator.from_function(_plain, str(other)) is None
