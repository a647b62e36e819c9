"""Sphinx configuration of the optnav documentation site.

Build (what ``.ci/run`` does)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

At build time this file

* links ``notebooks/`` into the source tree as ``docs/notebooks`` (generated, git-ignored), so
  myst-nb executes the three notebooks where they live (``Path.cwd()`` is ``notebooks/``, as
  in ``tests/test_notebooks.py``) at full size unless the environment sets
  ``OPTNAV_NOTEBOOK_SMALL=1``; a cell error fails the build;
* walks the ``optnav`` package (``pkgutil``, every public module, whatever its name today)
  and hands the autosummary templates in ``_templates/autosummary/`` one entry per public
  name, so the API reference follows the tree; a name of ``optnav.__all__`` missing from the
  generated pages fails the build (``_check_api_coverage``);
* serves MathJax 3 from ``_static`` when it can (``npm install mathjax@3`` into
  ``docs/_vendor``, git-ignored), else from the CDN (``OPTNAV_DOCS_MATHJAX=local`` makes a
  missing local copy an error, ``=cdn`` skips npm);
* writes ``docs/_generated/benchmark_plots.md``: every PNG under ``benchmarks/results/``
  that ``benchmarks/README.md`` does not already show.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import shutil
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))

import optnav  # noqa: E402

# -- Project -----------------------------------------------------------------------------------

project = "optnav"
author = "optnav developers"
copyright = "optnav developers, BSD-3-Clause"  # Sphinx reads this name
release = optnav.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_nb",
]

templates_path = ["_templates"]
exclude_patterns = [
    "_build",
    "_vendor",
    "Makefile",
    "**/.ipynb_checkpoints",
    "_generated/*.md",  # included by other pages, not pages of their own
    "notebooks/*.md",
    "notebooks/*.py",
]
# .rst first: autosummary writes its stub pages (reStructuredText) with the first suffix.
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"

# Pages written by other engineers may jump heading levels; and
# pages included from outside docs/ may link to files that are not pages.
suppress_warnings = ["myst.header"]

# -- MyST / myst-nb ----------------------------------------------------------------------------

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "attrs_inline"]
myst_dmath_double_inline = True
myst_heading_anchors = 3

nb_execution_mode = os.environ.get("OPTNAV_DOCS_NB_EXECUTION", "force")
nb_execution_timeout = 600
nb_execution_raise_on_error = True  # a notebook cell error fails the build
nb_execution_show_tb = True
nb_execution_in_temp = False  # the notebooks run in notebooks/ (they read ../examples)
nb_merge_streams = True
nb_execution_excludepatterns: list[str] = []

# The notebooks run at full size (about 25 s for the three on two cores); set
# OPTNAV_NOTEBOOK_SMALL=1 in the environment for the small size that tests/test_notebooks.py uses.
os.environ.setdefault("MPLBACKEND", "Agg")


def _link_notebooks() -> None:
    """``docs/notebooks`` -> ``../notebooks`` (a symlink; a copy where links are not allowed)."""
    link = DOCS / "notebooks"
    target = ROOT / "notebooks"
    if link.is_symlink() or link.exists():
        if link.is_symlink() and link.resolve() == target.resolve():
            return
        if link.is_symlink() or link.is_file():
            link.unlink()
        else:
            shutil.rmtree(link)
    try:
        link.symlink_to(os.path.relpath(target, DOCS), target_is_directory=True)
    except OSError:  # pragma: no cover - no symlinks: copy, with the examples beside
        shutil.copytree(target, link, ignore=shutil.ignore_patterns("*.py", ".ipynb_checkpoints"))


_link_notebooks()

# -- API reference: every public module and name ------------------------------------------------

autosummary_generate = True
autosummary_generate_overwrite = True
autosummary_imported_members = False
autosummary_ignore_module_all = False

autodoc_typehints = "none"  # numpydoc's Parameters sections carry the types
autodoc_member_order = "bysource"

numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

_API_DIR = DOCS / "api" / "generated"


def _is_public_module(name: str) -> bool:
    return not any(part.startswith("_") for part in name.split("."))


def _public_modules() -> list[str]:
    """Every public module of optnav, found by walking the package (nothing hand-listed)."""
    names = ["optnav"]
    for info in pkgutil.walk_packages(optnav.__path__, prefix="optnav.", onerror=lambda _: None):
        if _is_public_module(info.name):
            names.append(info.name)
    return sorted(names)


def _kind(obj: object) -> str:
    if inspect.isclass(obj):
        return "exception" if issubclass(obj, BaseException) else "class"
    if inspect.isroutine(obj) or (callable(obj) and hasattr(obj, "__wrapped__")):
        return "function"
    if inspect.ismodule(obj):
        return "module"
    return "data"


def _attr_docs(modname: str) -> set[str]:
    """Module-level names with a ``#:`` doc comment (what autodoc documents as data)."""
    from sphinx.pycode import ModuleAnalyzer

    try:
        analyzer = ModuleAnalyzer.for_module(modname)
        return {name for (scope, name) in analyzer.find_attr_docs() if scope == ""}
    except Exception:  # no source: no doc comments
        return set()


def _listed_names(mod) -> list[str]:
    """The public names of a module: its ``__all__``, else what it defines itself."""
    if hasattr(mod, "__all__"):
        return [n for n in mod.__all__ if isinstance(n, str)]
    docs = _attr_docs(mod.__name__)
    names = []
    for name, obj in vars(mod).items():
        if name.startswith("_") or inspect.ismodule(obj):
            continue
        if _kind(obj) in ("class", "exception", "function"):
            if getattr(obj, "__module__", None) == mod.__name__:
                names.append(name)
        elif name in docs:
            names.append(name)
    return names


_IMPORT_FAILURES: list[str] = []


def _build_api_index() -> dict[str, dict]:
    """module -> {"submodules", "entries"}; an entry is a dict(name, kind, target, own).

    ``own``: documented on this module's page (a stub page per object). Otherwise the name is
    a re-export and ``target`` names the page where it is documented (the defining module, when
    that module is public and lists it). ``optnav`` itself documents every name of its
    ``__all__`` (the user-facing API) and links data aliases to their definition.
    """
    modules = {}
    for name in _public_modules():
        try:
            modules[name] = importlib.import_module(name)
        except Exception as exc:  # reported by the coverage check
            _IMPORT_FAILURES.append(f"{name} (import failed: {exc!r})")
    listed = {name: _listed_names(mod) for name, mod in modules.items()}
    docs = {name: _attr_docs(name) for name in modules}

    def defining(name: str, obj: object) -> str | None:
        """The public module that defines obj (and lists it), else None."""
        kind = _kind(obj)
        if kind in ("class", "exception", "function"):
            home = getattr(obj, "__module__", None)
            qual = getattr(obj, "__qualname__", name)
            if home in modules and "." not in qual and qual in listed[home]:
                return f"{home}.{qual}"
            return None
        for modname in modules:  # data: the module whose doc comment documents it
            if name in docs[modname] and getattr(modules[modname], name, None) is obj:
                return f"{modname}.{name}"
        return None

    index = {}
    for modname, mod in modules.items():
        entries = []
        for name in listed[modname]:
            try:
                obj = getattr(mod, name)
            except AttributeError:
                _IMPORT_FAILURES.append(f"{modname}.{name} (in __all__ but not defined)")
                continue
            kind = _kind(obj)
            if kind == "module":
                continue
            target = defining(name, obj)
            own = target in (None, f"{modname}.{name}") or (modname == "optnav" and kind != "data")
            entries.append({"name": name, "kind": kind, "target": target or f"{modname}.{name}",
                            "own": own})
        for e in entries:  # autosummary wants names relative to the current module
            e["rel"] = e["target"].removeprefix(modname + ".")
        subs = sorted(m.rpartition(".")[2] for m in modules if m.rpartition(".")[0] == modname)
        index[modname] = {"submodules": subs, "entries": entries}
    return index


_LIST_START = re.compile(r"^(\.\. |[-*+] |\d+[.)] |#\. |>>>|[-=~^]{3,}$)")
_KWARGS = re.compile(r"(?<![\\*`\w])\*\*(?=[A-Za-z_]\w*(?:[,)\]\s]|$))(?![^`]*\w\*\*)")


def _escape_kwargs(line: str) -> str:
    """``f(x, **options)`` in prose: escape a ``**`` that opens no strong emphasis."""
    parts = re.split(r"(``.*?``|`[^`]*`)", line)
    for i in range(0, len(parts), 2):
        parts[i] = _KWARGS.sub(r"\\*\\*", parts[i])
    return "".join(parts)


def _plain_text_formulas(app, what, name, obj, options, lines) -> None:
    """Render optnav's plain-text formula displays as literal blocks.

    The docstrings display formulas as an indented block after a blank line (as the Markdown
    pages do); reStructuredText would read that as a block quote and parse ``|s|_j`` or
    ``**2`` inside it as markup. An indented block after a blank line whose paragraph starts
    at column 0 (not a list, directive, doctest, heading, or already ``::``) becomes a literal
    block; ``**options`` in prose is escaped.
    """
    out: list[str] = []
    in_literal = False
    for i, line in enumerate(lines):
        indented = line.startswith("    ")
        if in_literal and line.strip() and not line.startswith(" "):
            in_literal = False
        if (not in_literal and indented and i >= 2 and not lines[i - 1].strip()):
            k = i - 2
            while k >= 0 and not lines[k].strip():
                k -= 1
            prev = lines[k] if k >= 0 else ""
            if (prev.strip() and not prev.startswith(" ") and not prev.rstrip().endswith("::")
                    and not _LIST_START.match(prev)
                    and not (k + 1 < len(lines) and re.match(r"^[-=~^]{3,}$", lines[k + 1]))):
                j = len(out) - 1 - (i - 1 - k)  # index of prev in out
                if prev.rstrip().endswith(":"):
                    out[j] = out[j].rstrip() + ":"
                else:
                    out.insert(len(out), "::")
                    out.append("")
                in_literal = True
        out.append(line if in_literal else _escape_kwargs(line))
    lines[:] = out


def _data_value(fullname: str) -> str:
    modname, _, name = fullname.rpartition(".")
    value = getattr(importlib.import_module(modname), name)
    return repr(value) if isinstance(value, (str, int, float, tuple)) and len(repr(value)) < 80 else ""


API_INDEX = _build_api_index()
# Lazily loaded names (optnav.__getattr__) become visible to autosummary's import machinery.
for _name in optnav.__all__:
    if _name not in vars(optnav):
        setattr(optnav, _name, getattr(optnav, _name))

# Stale stubs of modules renamed since the last build would be built and fail: start afresh.
shutil.rmtree(_API_DIR, ignore_errors=True)

autosummary_context = {"optnav_api": API_INDEX,
                       "optnav_values": {f"{m}.{e['name']}": _data_value(f"{m}.{e['name']}")
                                         for m, v in API_INDEX.items() for e in v["entries"]
                                         if e["kind"] == "data"},
                       # classes whose bases say something (not just ``object``): "Bases:" shown
                       "optnav_bases": sorted({f"{m}.{e['name']}" for m, v in API_INDEX.items()
                                               for e in v["entries"] if e["kind"] == "class"
                                               and getattr(importlib.import_module(m), e["name"]
                                                           ).__bases__ != (object,)})}


def _check_api_coverage(app, exception) -> None:
    """Fail the build if a name of ``optnav.__all__`` or a public module has no API page."""
    if exception is not None or app.builder.format != "html":
        return
    from sphinx.errors import ExtensionError

    found = set(app.env.domaindata["py"]["objects"]) | set(app.env.domaindata["py"]["modules"])
    missing = [f"optnav.{n}" for n in optnav.__all__ if f"optnav.{n}" not in found]
    missing += [m for m in API_INDEX if m not in found] + _IMPORT_FAILURES
    if missing:
        raise ExtensionError("API reference misses: " + ", ".join(missing))


# -- MathJax: local copy from npm, CDN as the fallback ------------------------------------------

_VENDOR = DOCS / "_vendor"
_MATHJAX_VERSION = "3.2.2"
_MATHJAX_FILES = ("tex-mml-chtml.js", "input", "output/chtml", "output/chtml.js", "ui", "a11y",
                  "adaptors", "core.js", "loader.js", "startup.js")


def _local_mathjax() -> Path | None:
    """``docs/_vendor/static`` holding ``mathjax/tex-mml-chtml.js``, installed with npm if needed."""
    mode = os.environ.get("OPTNAV_DOCS_MATHJAX", "auto")
    static = _VENDOR / "static"
    if (static / "mathjax" / "tex-mml-chtml.js").exists():
        return static
    if mode == "cdn":
        return None
    npm = shutil.which("npm")
    es5 = _VENDOR / "node_modules" / "mathjax" / "es5"
    if npm and not es5.exists():
        _VENDOR.mkdir(exist_ok=True)
        subprocess.run([npm, "install", "--prefix", str(_VENDOR), "--no-save", "--no-audit",
                        "--no-fund", "--no-package-lock", f"mathjax@{_MATHJAX_VERSION}"],
                       check=False, stdout=subprocess.DEVNULL)
    if es5.exists():
        dest = static / "mathjax"
        for rel in _MATHJAX_FILES:
            src = es5 / rel
            if src.is_dir():
                shutil.copytree(src, dest / rel, dirs_exist_ok=True)
            elif src.exists():
                (dest / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dest / rel)
        return static
    if mode == "local":
        raise RuntimeError("OPTNAV_DOCS_MATHJAX=local but MathJax could not be installed with npm")
    print("optnav docs: MathJax from the CDN (npm not available)", file=sys.stderr)
    return None


_MATHJAX_STATIC = _local_mathjax()
html_static_path = ["_static"]
html_css_files = ["optnav.css"]
if _MATHJAX_STATIC is not None:
    html_static_path.append(str(_MATHJAX_STATIC))
    mathjax_path = "mathjax/tex-mml-chtml.js"
# else: Sphinx's default, MathJax 3 from the jsDelivr CDN.

# -- Benchmark plots ----------------------------------------------------------------------------


def _write_benchmark_gallery() -> None:
    """Every committed PNG under benchmarks/results/ not already shown by benchmarks/README.md."""
    out = DOCS / "_generated"
    out.mkdir(exist_ok=True)
    readme = ROOT / "benchmarks" / "README.md"
    shown = readme.read_text(encoding="utf-8") if readme.exists() else ""
    results = ROOT / "benchmarks" / "results"
    lines = []
    for png in sorted(results.rglob("*.png")):
        rel = png.relative_to(ROOT / "benchmarks").as_posix()
        if rel in shown or rel.startswith("results/quick/"):
            continue
        label = png.relative_to(results).as_posix()
        lines += [f"### `{label}`", "", f"```{{image}} ../benchmarks/{rel}", f":alt: {label}",
                  ":width: 90%", "```", ""]
    if not lines:
        lines = ["Every plot is shown above.", ""]
    text = "\n".join(lines)
    target = out / "benchmark_plots.md"
    if not target.exists() or target.read_text(encoding="utf-8") != text:
        target.write_text(text, encoding="utf-8")


_write_benchmark_gallery()

# -- HTML ---------------------------------------------------------------------------------------

html_theme = "pydata_sphinx_theme"
html_title = f"optnav {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 6,
    "navbar_align": "left",
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
    "secondary_sidebar_items": ["page-toc", "sourcelink"],
}
html_context = {"default_mode": "light"}
html_show_sourcelink = True
html_last_updated_fmt = None


def setup(app):
    app.connect("build-finished", _check_api_coverage)
    app.connect("autodoc-process-docstring", _plain_text_formulas, priority=400)  # before numpydoc
    return {"parallel_read_safe": True}
