"""Names a package re-exports from its modules, imported on first use (PEP 562), so that importing the package stays
cheap: ``import sb3_dbc`` does not import dm-control, MuJoCo, Ray, matplotlib or scikit-learn until a name that needs
them is used. ``from package import name``, ``package.name``, ``from package import *`` and ``dir(package)`` behave as
with eager imports.
"""

from __future__ import annotations

import importlib
import importlib.util
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str,
    exports: Mapping[str, Sequence[str]],
    namespace: dict[str, Any],
    renamed: Mapping[str, str] | None = None,
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module-level ``__getattr__`` and ``__dir__`` of a package that re-exports names lazily::

        _LAZY_EXPORTS = {"sb3_dbc.envs.dmc": ("make_dmc_env",)}
        __getattr__, __dir__ = lazy_exports(__name__, _LAZY_EXPORTS, globals())

    A listed name is imported from its module at its first lookup and stored in the package, so later lookups do
    not come back here. Any other name that is a submodule of the package is imported too, as eager imports of the
    subpackages used to make ``import sb3_dbc; sb3_dbc.analysis`` work.

    :param package: the package's ``__name__``.
    :param exports: module name -> the names the package re-exports from it.
    :param namespace: the package's ``globals()``.
    :param renamed: old name -> the listed name that replaced it: still importable, with a ``DeprecationWarning``,
        and left out of ``dir()``.
    :return: ``__getattr__`` and ``__dir__`` (``dir()`` lists the package's globals and every listed name).
    """
    owners: dict[str, str] = {}
    for module, names in exports.items():
        for name in names:
            if name in owners:
                raise ValueError(f"{package}: {name!r} is re-exported from both {owners[name]} and {module}")
            owners[name] = module

    renamed = dict(renamed or {})
    for old, new in renamed.items():
        if new not in owners:
            raise ValueError(f"{package}: {old!r} is renamed to {new!r}, which is not re-exported")

    def __getattr__(name: str) -> Any:
        if name in renamed:
            warnings.warn(
                f"{package}.{name} is now {package}.{renamed[name]}; the old name will be removed",
                DeprecationWarning,
                stacklevel=2,
            )
            return __getattr__(renamed[name])
        module = owners.get(name)
        if module is not None:
            value = getattr(importlib.import_module(module), name)
        elif not name.startswith("_") and importlib.util.find_spec(f"{package}.{name}") is not None:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *owners})

    return __getattr__, __dir__
