"""Sphinx configuration of the sb3-dbc documentation: MyST Markdown pages, an API reference generated from
``__all__``, the Read the Docs theme. Build it with ``make docs`` (strict: ``-W -n``, every warning is an error and
every cross-reference must resolve).

The API reference is not a hand-written list of modules. :func:`write_api_pages` walks the package when the build
starts and writes ``docs/api/*.rst`` (generated, not committed):

- every module that declares ``__all__`` (``sb3_dbc`` itself, its subpackages and the modules that have one) is
  a documented module, and every name of its ``__all__`` is documented exactly once, at the shallowest documented
  module that exports it other than ``sb3_dbc`` itself (``DBCSAC`` at ``sb3_dbc.dbc``), or at ``sb3_dbc`` when only
  the top level exports it;
- a documented module gets a page when at least one name is documented there; a module whose names are all
  documented higher up (``sb3_dbc.envs.dmc``, re-exported by ``sb3_dbc.envs``), and every module without
  ``__all__``, is listed with its docstring's first paragraph in the "Modules" section of the nearest page above
  it, so that ``:mod:`` references to it resolve;
- every other public path of a name resolves to where it is documented (:func:`resolve_public_path`): the guides
  write ``sb3_dbc.DBCSAC``, the docstrings ``sb3_dbc.sharing.load_policy``, and both land on the one entry.

So a module split into a package, or a name moved between modules, needs no change here as long as the public
names stay importable from their ``__all__``.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

DOCS = Path(__file__).resolve().parent
REPOSITORY = DOCS.parent
sys.path.insert(0, str(REPOSITORY))
# Importing dm-control needs a GL backend name; no rendering happens during the build.
os.environ.setdefault("MUJOCO_GL", "egl")

import sb3_dbc  # noqa: E402

project = "sb3-dbc"
author = "sb3-dbc developers"
copyright = "sb3-dbc developers"
release = sb3_dbc.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.viewcode",
    "sphinx_rtd_theme",
    # MathJax 3 served from the built site itself: the default loads it from a CDN, which an offline reader lacks.
    "sphinx-mathjax-offline",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
# -n whatever runs the build (make docs, Read the Docs): every cross-reference must resolve.
nitpicky = True
# results/ holds the benchmark scripts' data files (tables written by --publish, per-run READMEs): the results
# pages include or link them; they are not pages of their own.
exclude_patterns = ["_build", "results/**"]

myst_enable_extensions = ["colon_fence", "dollarmath", "deflist"]
# Anchors for ## and ### headings, so pages can link to a section (`results.md#1b-three-times-the-budget...`).
myst_heading_anchors = 3

html_theme = "sphinx_rtd_theme"
html_title = f"sb3-dbc {release}"
html_theme_options = {"navigation_depth": 3, "collapse_navigation": False}
html_static_path = ["_static"]
html_css_files = ["custom.css"]

# -- API reference -----------------------------------------------------------------------------------------------

autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented_params"
autodoc_class_signature = "separated"
# A method that overrides Gymnasium's or SB3's without a docstring of its own is not documented with theirs
# (Google-style text that reST cannot read, about the base class).
autodoc_inherit_docstrings = False

# No intersphinx: the build machines reach no network, so no inventory of torch, numpy, Gymnasium or SB3 can be
# fetched. A reference into one of these packages (a type hint such as ``torch.Tensor``, a base class such as
# ``stable_baselines3.sac.sac.SAC``) therefore has no target; it is shown as plain code. Every reference into
# sb3_dbc itself, and every name that is not a third-party package's, must still resolve (``-n``).
THIRD_PARTY_PACKAGES = (
    "collections",
    "dm_control",
    "gymnasium",
    "gym",
    "highway_env",
    "io",
    "numpy",
    "np",
    "optuna",
    "os",
    "pathlib",
    "rl_zoo3",
    "safetensors",
    "skimage",
    "sklearn",
    "types",
    "stable_baselines3",
    "th",
    "torch",
    "typing",
    "abc",
    "argparse",
    "enum",
    "matplotlib",
    "mujoco",
    "zipfile",
)
# Names that string annotations render without their module (``Any``, ``Path``...); a bare class name of a
# third-party package (SB3's ``VecEnv``) is recognised by :func:`_third_party_class`.
BUILTIN_NAMES = (
    "Any",
    "Callable",
    "ClassVar",
    "Generator",
    "Iterable",
    "Iterator",
    "Literal",
    "Mapping",
    "NamedTuple",
    "Optional",
    "Path",
    "Sequence",
    "TypeVar",
    "Union",
)
nitpick_ignore_regex = [
    (r"py:.*", rf"({'|'.join(re.escape(name) for name in THIRD_PARTY_PACKAGES)})(\..*)?"),
    (r"py:.*", rf"({'|'.join(BUILTIN_NAMES)})"),
]

API = DOCS / "api"


def _public_modules() -> list[ModuleType]:
    """``sb3_dbc`` and every module of it, imported (an import error stops the build)."""

    def fail(name: str) -> None:
        raise ImportError(f"docs: cannot import {name} to document it")

    modules = [sb3_dbc]
    for info in pkgutil.walk_packages(sb3_dbc.__path__, "sb3_dbc.", onerror=fail):
        if info.name.endswith("__main__"):
            continue
        modules.append(importlib.import_module(info.name))
    return modules


def _depth(module: ModuleType) -> int:
    return module.__name__.count(".")


def _directive(obj: Any) -> str:
    if inspect.isclass(obj):
        return "autoexception" if issubclass(obj, BaseException) else "autoclass"
    if inspect.isfunction(obj) or inspect.isbuiltin(obj):
        return "autofunction"
    return "autodata"


def _show_value(obj: Any) -> bool:
    """Short scalar constants show their value; tables (dicts of classes, tuples of presets) would be a wall."""
    if isinstance(obj, bool | int | float | str) and len(repr(obj)) <= 60:
        return True
    return isinstance(obj, tuple) and all(isinstance(item, str | int | float) for item in obj) and len(repr(obj)) <= 80


def _summary(module: ModuleType) -> str:
    """The first paragraph of a module's docstring, as one reST paragraph. Shown on its package's page, so a
    Python-relative target (``:mod:`.arguments``` in ``objective_sac/optimizers.py``) is made absolute."""
    doc = inspect.getdoc(module) or ""
    package = module.__name__ if hasattr(module, "__path__") else module.__name__.rpartition(".")[0]
    paragraph = " ".join(doc.split("\n\n")[0].split())
    return re.sub(r"(:[a-z:]+:`)~?\.([\w.]+)`", rf"\1~{package}.\2`", paragraph)


#: Every public path (``sb3_dbc.DBCSAC``, ``sb3_dbc.dbc.DBCSAC``) -> the path it is documented at.
PUBLIC_PATHS: dict[str, str] = {}
#: id() of every documented class and function -> the path it is documented at.
DOCUMENTED_OBJECTS: dict[int, str] = {}


def write_api_pages() -> None:
    """Write ``docs/api/index.rst`` and one page per documented module (see this file's docstring)."""
    modules = _public_modules()
    documented = [module for module in modules if hasattr(module, "__all__")]
    exporters: dict[tuple[str, int], list[ModuleType]] = {}
    objects: dict[tuple[str, int], Any] = {}
    for module in documented:
        for name in module.__all__:
            if not hasattr(module, name):
                raise AttributeError(f"docs: {module.__name__}.__all__ lists {name!r}, which the module does not define")
            obj = getattr(module, name)
            exporters.setdefault((name, id(obj)), []).append(module)
            objects[(name, id(obj))] = obj

    home: dict[tuple[str, int], ModuleType] = {}
    for key, modules_of_name in exporters.items():
        below_top = [module for module in modules_of_name if module is not sb3_dbc]
        home[key] = min(below_top, key=lambda m: (_depth(m), m.__name__)) if below_top else sb3_dbc
        for module in modules_of_name:
            PUBLIC_PATHS[f"{module.__name__}.{key[0]}"] = f"{home[key].__name__}.{key[0]}"
        if inspect.isclass(objects[key]) or inspect.isfunction(objects[key]):
            DOCUMENTED_OBJECTS[key[1]] = f"{home[key].__name__}.{key[0]}"

    pages = [
        module for module in documented if any(home[(name, id(getattr(module, name)))] is module for name in module.__all__)
    ]
    if sb3_dbc not in pages:
        pages.insert(0, sb3_dbc)
    page_names = {module.__name__ for module in pages}

    def page_of(module_name: str) -> str:
        while module_name not in page_names:
            module_name = module_name.rpartition(".")[0]
        return module_name

    listed_on: dict[str, list[ModuleType]] = {}
    for module in modules:
        if module.__name__ not in page_names:
            listed_on.setdefault(page_of(module.__name__.rpartition(".")[0]), []).append(module)

    API.mkdir(exist_ok=True)
    for stale in API.glob("*.rst"):
        stale.unlink()
    for module in pages:
        _write_page(module, home, listed_on.get(module.__name__, []))
    _write_index(pages, home)


def _write_page(module: ModuleType, home: dict[tuple[str, int], ModuleType], listed: list[ModuleType]) -> None:
    name = module.__name__
    lines = [name, "=" * len(name), "", f".. automodule:: {name}", "   :no-members:", ""]
    elsewhere = []
    for public in module.__all__:
        obj = getattr(module, public)
        owner = home[(public, id(obj))]
        if owner is not module:
            elsewhere.append(f":py:obj:`~{owner.__name__}.{public}`")
            continue
        directive = _directive(obj)
        lines.append(f".. {directive}:: {name}.{public}")
        if directive == "autodata" and not _show_value(obj):
            lines.append("   :no-value:")
        lines.append("")
    if elsewhere:
        lines += ["Also exported here, documented where they belong: " + ", ".join(elsewhere) + ".", ""]
    if listed:
        lines += ["Modules", "-------", ""]
        for submodule in sorted(listed, key=lambda m: m.__name__):
            lines += [f".. py:module:: {submodule.__name__}", ""]
            exported = [
                f":py:obj:`~{home[(public, id(getattr(submodule, public)))].__name__}.{public}`"
                for public in getattr(submodule, "__all__", [])
            ]
            text = f"``{submodule.__name__}``: {_summary(submodule)}"
            if exported:
                text += " Its names: " + ", ".join(exported) + "."
            lines += [text, ""]
    (API / f"{name}.rst").write_text("\n".join(lines))


def _write_index(pages: list[ModuleType], home: dict[tuple[str, int], ModuleType]) -> None:
    lines = [
        "API reference",
        "=============",
        "",
        "Generated from the docstrings of every name in ``sb3_dbc.__all__`` and in the ``__all__`` of its",
        "subpackages and modules. Each name is documented once, where it belongs; its other import paths",
        "(``sb3_dbc.DBCSAC`` and ``sb3_dbc.dbc.DBCSAC``) are the same object.",
        "",
        "The top-level names (``from sb3_dbc import ...``):",
        "",
        ".. list-table::",
        "   :header-rows: 1",
        "   :widths: 30 70",
        "",
        "   * - name",
        "     - what it is",
    ]
    for public in sb3_dbc.__all__:
        obj = getattr(sb3_dbc, public)
        owner = home[(public, id(obj))].__name__
        doc = inspect.getdoc(obj) if _directive(obj) != "autodata" else ""
        # The row is out of the docstring's module: a relative role there would not resolve, so roles become code.
        first = re.sub(r":[a-z:]+:`~?([^`<]*?)(?: <[^`]*>)?`", r"``\1``", " ".join((doc or "").split("\n\n")[0].split()))
        lines += [f"   * - :py:obj:`{public} <{owner}.{public}>`", f"     - {first or '(see its entry)'}"]
    lines += ["", ".. toctree::", "   :maxdepth: 1", "", *[f"   {module.__name__}" for module in pages], ""]
    (API / "index.rst").write_text("\n".join(lines))


def _locate(path: str) -> list[Any] | None:
    """The objects along a dotted path (the module, then each attribute), or None when it names nothing."""
    parts = path.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            chain = [importlib.import_module(".".join(parts[:cut]))]
        except ImportError:
            continue
        for attribute in parts[cut:]:
            if not hasattr(chain[-1], attribute):
                return None
            chain.append(getattr(chain[-1], attribute))
        return chain
    return None


def _contexts(node: Any) -> list[str]:
    """Where a relative reference may be found: the page's module and class, and the object whose docstring holds
    it, as Python defines it (``sb3_dbc.sharing.config.allowed_classes``: its module, its class)."""
    module, cls = node.get("py:module"), node.get("py:class")
    contexts = [f"{module}.{cls}", module] if module and cls else [module] if module else []
    source = re.search(r"docstring of ([\w.]+)", node.source or "")
    if source:
        parts = source.group(1).split(".")
        contexts += [".".join(parts[:cut]) for cut in range(len(parts), 1, -1)]
    for context in list(contexts):
        chain = _locate(context)
        if chain and (inspect.isclass(chain[-1]) or inspect.isfunction(chain[-1])):
            contexts += [f"{chain[-1].__module__}.{chain[-1].__qualname__}", chain[-1].__module__]
    return list(dict.fromkeys(contexts))


def resolve_public_path(app: Any, env: Any, node: Any, contnode: Any) -> Any:
    """Resolve a Python reference that Sphinx's own lookup missed.

    - Another public path of a documented name (``sb3_dbc.DBCSAC`` for ``sb3_dbc.dbc.DBCSAC``), or the name as
      its defining module imports it (``AuxiliaryObjective`` inside ``sb3_dbc.objective_sac.objective_sac``):
      linked to the one place it is documented, members included.
    - A name that exists but is in no ``__all__`` (a helper a docstring mentions, a method inherited from SB3):
      shown as code, without a link.
    - A name that does not exist (a typo, a renamed or removed function): left unresolved, so ``-n`` fails.
    """
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"]
    domain = env.get_domain("py")
    candidates = [target] + [f"{context}.{target}" for context in _contexts(node)]
    exists = False
    for candidate in candidates:
        chain = _locate(candidate)
        if chain is None:
            continue
        exists = True
        parts = candidate.split(".")
        start = len(parts) - len(chain) + 1  # parts[:start] name chain[0], the module
        for depth in range(len(chain) - 1, -1, -1):
            prefix = ".".join(parts[: start + depth])
            documented = PUBLIC_PATHS.get(prefix) or DOCUMENTED_OBJECTS.get(id(chain[depth]))
            if documented is None:
                continue
            full = ".".join([documented, *parts[start + depth :]])
            for typ in dict.fromkeys([node["reftype"], "obj"]):
                resolved = domain.resolve_xref(env, node["refdoc"], app.builder, typ, full, node, contnode)
                if resolved is not None:
                    return resolved
    if exists or (node["reftype"] == "attr" and _contexts(node)) or _third_party_class(node):
        # An instance attribute (``self.env``) cannot be looked up on the class; the class itself exists.
        return contnode
    return None


def _third_party_class(node: Any) -> bool:
    """A bare class name in a type hint (``BaseAlgorithm``, imported only for type checking) that one of
    :data:`THIRD_PARTY_PACKAGES` defines: that package's class, shown as code like its dotted references."""
    target = node["reftarget"]
    if node["reftype"] != "class" or "." in target:
        return False
    return any(
        name.partition(".")[0] in THIRD_PARTY_PACKAGES and getattr(module, target, None) is not None
        for name, module in list(sys.modules.items())
        if module is not None
    )


def clear_inherited_data_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """A constant without a ``#:`` comment would show its type's docstring (``dict``'s, ``tuple``'s): show none."""
    if what in ("data", "attribute") and lines and "\n".join(lines).strip() == (inspect.getdoc(type(obj)) or "").strip():
        lines.clear()


def setup(app: Any) -> dict[str, bool]:
    app.connect("builder-inited", lambda _app: write_api_pages())
    app.connect("missing-reference", resolve_public_path)
    app.connect("autodoc-process-docstring", clear_inherited_data_docstring)
    return {"parallel_read_safe": True}
