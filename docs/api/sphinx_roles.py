"""A griffe extension for the API reference: Sphinx roles in docstrings become links.

The docstrings are written for ``help()`` and IDEs, with Sphinx roles such as
``:class:`Scenario``` and ``:func:`~agc_env.scenario.save_suite```. mkdocstrings
renders Markdown, so each role is rewritten before rendering: the target is looked up
the way Python would see the name from the docstring's object (its class, its module,
then as a dotted import path), and becomes a cross-reference to where that object is
documented. A target that names nothing is logged as a warning, which
``mkdocs build --strict`` turns into a failed build: a broken reference is caught
when the docs are built, not by a reader.

Loaded by ``mkdocs.yml`` (``extensions: [docs/api/sphinx_roles.py]``).
"""

from __future__ import annotations

import builtins
import html
import importlib
import importlib.machinery
import logging
import re
from typing import Any

import griffe

_log = logging.getLogger("mkdocs.plugins.sphinx_roles")
ROLE_RE = re.compile(
    r":(?:py:)?(?P<role>class|func|meth|mod|data|attr|obj|exc|const):`(?P<body>[^`]+)`"
)
_MISSING = object()


def _import_walk(path: str) -> Any:
    """The object at dotted ``path`` (modules imported, attributes looked up, lazy
    package exports included), or ``_MISSING``."""
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            value: Any = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for name in parts[i:]:
            value = getattr(value, name, _MISSING)
            if value is _MISSING:
                return _MISSING
        return value
    return _MISSING


def _canonical(value: Any, written: str) -> str:
    """Where the object is documented: its defining module and qualified name."""
    if isinstance(getattr(value, "__spec__", None), importlib.machinery.ModuleSpec):
        return value.__name__
    module, qualname = getattr(value, "__module__", None), getattr(value, "__qualname__", None)
    if isinstance(module, str) and isinstance(qualname, str) and "<" not in qualname:
        return f"{module}.{qualname}"
    return written  # a constant or attribute: the path as written


def resolve(target: str, obj: griffe.Object) -> str | None:
    """The documented path of ``target`` as seen from ``obj``'s docstring, or None.

    Names are looked up in the object, its class, its module and its package (griffe's
    static view, which knows instance attributes; then the module at run time, which
    knows lazy exports), then as a dotted import path and among the builtins.
    """
    first, _, rest = target.partition(".")
    scope: griffe.Object | None = obj
    while scope is not None:
        member = scope.members.get(first) if scope.name != first else scope
        if member is not None:
            base = member.target_path if member.is_alias else member.path
            path = f"{base}.{rest}" if rest else base
            value = _import_walk(path)
            if value is not _MISSING:
                return _canonical(value, path)
            return path if _static_lookup(member, rest) else None
        if scope.is_module:  # a name the module exports lazily (a module __getattr__)
            value = _import_walk(f"{scope.path}.{target}")
            if value is not _MISSING:
                return _canonical(value, f"{scope.path}.{target}")
        scope = scope.parent
    value = _import_walk(target)
    if value is not _MISSING:
        return _canonical(value, target)
    if not rest and hasattr(builtins, first):
        return f"builtins.{first}"
    return None


def _static_lookup(obj: griffe.Object | griffe.Alias, rest: str) -> bool:
    """Whether griffe knows ``obj.rest`` (an instance attribute, say)."""
    try:
        for name in rest.split(".") if rest else ():
            obj = obj.members[name]
    except (KeyError, griffe.AliasResolutionError, griffe.CyclicAliasError):
        return False
    return True


def rewrite(text: str, obj: griffe.Object) -> str:
    """``text`` with every Sphinx role replaced by a cross-reference (or warned about)."""

    def replace(m: re.Match) -> str:
        body = m["body"].strip()
        title, _, explicit = body.partition(" <")
        if explicit:
            target = explicit.rstrip(">").strip()
        else:
            target = body.lstrip("~")
            title = target.rsplit(".", 1)[-1] if body.startswith("~") else target
        target = target.removesuffix("()").lstrip(".")
        path = resolve(target, obj)
        if path is None:
            where = f"{obj.relative_filepath}:{obj.lineno}" if obj.lineno else obj.path
            _log.warning(
                "%s: the docstring of %s refers to %s, which names nothing",
                where,
                obj.path,
                m[0],
            )
            return f"`{title}`"
        return (
            f'<autoref identifier="{html.escape(path)}" optional>'
            f"<code>{html.escape(title)}</code></autoref>"
        )

    return ROLE_RE.sub(replace, text)


class SphinxRoles(griffe.Extension):
    """Rewrites the Sphinx roles of every docstring of a loaded package."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs) -> None:
        stack: list[griffe.Object] = [pkg]
        while stack:
            obj = stack.pop()
            if obj.docstring is not None:
                obj.docstring.value = rewrite(obj.docstring.value, obj)
            stack.extend(m for m in obj.members.values() if not m.is_alias)
