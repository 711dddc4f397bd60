"""The page's JavaScript modules, and the import map that loads each of them with the token.

Every request to the console must carry the token, and a module's imports drop the query it
was loaded with: ``three.module.js?token=T`` imports ``./three.core.js``, which the browser asks
for without it. So the page's import map names every module the page may load, its own and
the npm packages', with its URL and the token. :class:`ModuleMap` finds them by following the
``import`` and ``export ... from`` statements from the page's entry module, once.

What is served of the npm packages (``web/node_modules``, filled by ``make install``) is
:data:`SERVED`: JavaScript files under these folders only, never a package's other files.
"""

from __future__ import annotations

import json
import posixpath
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from urllib.parse import quote

# npm package -> the folders of it that are served (JavaScript files only).
SERVED: dict[str, tuple[str, ...]] = {
    "three": ("build/", "examples/jsm/"),
    "urdf-loader": ("src/",),
    "iwer": ("build/",),
}
# Bare specifiers the modules import -> the package file, or with a trailing slash the
# package folder a prefix stands for.
BARE: dict[str, str] = {
    "three": "three/build/three.module.js",
    "three/addons/": "three/examples/jsm/",
    "three/examples/jsm/": "three/examples/jsm/",
    "urdf-loader": "urdf-loader/src/URDFLoader.js",
    "iwer": "iwer/build/iwer.module.js",
}
PAGE = "/page/"  # the page's own modules (console/web/*.js)
VENDOR = "/vendor/"  # the npm packages' files
ENTRY = "console.js"

# A static import's specifier: `import x from 's'`, `import 's'`, `export ... from 's'`; and a
# dynamic import of a string literal, `import('s')` (a module the page loads only when needed).
_IMPORT = re.compile(
    r"""(?:^|[;\n}])\s*(?:import|export)\s*(?:[\w*{}\s,$]+?\sfrom\s*)?(['"])([^'"\n]+)\1"""
    r"""|\bimport\(\s*(['"])([^'"\n]+)\3\s*\)""",
)


def page_file(name: str) -> str:
    """One of the page's own files, shipped in the package (``console/web``)."""
    return (resources.files("affordgrasp.console") / "web" / name).read_text(encoding="utf-8")


def page_module_names() -> set[str]:
    """The page's own JavaScript modules (``console/web/*.js``)."""
    web = resources.files("affordgrasp.console") / "web"
    return {p.name for p in web.iterdir() if p.name.endswith(".js")}


def vendor_path(web_modules: Path, rel: str) -> Path | None:
    """The file of an npm package that ``/vendor/{rel}`` names, or None when it is not one
    that is served (another package, another folder, not JavaScript, outside the package)."""
    package, _, inner = rel.partition("/")
    if package not in SERVED or not inner.startswith(SERVED[package]) or not inner.endswith(".js"):
        return None
    root = (web_modules / package).resolve()
    path = (root / inner).resolve()
    if not path.is_relative_to(root) or not path.is_file():
        return None
    return path


def imports_of(source: str) -> list[str]:
    """The specifiers of a module's imports and re-exports (dynamic ones of a literal too), in
    order."""
    return [m.group(2) or m.group(4) for m in _IMPORT.finditer(_strip_comments(source))]


def _strip_comments(source: str) -> str:
    """The source with its block and line comments blanked (a commented-out import is no
    import). Strings holding ``//`` (URLs) are left alone: only a ``//`` at a line's start
    or after whitespace starts a comment here, which is enough for import statements."""
    source = re.sub(r"/\*.*?\*/", " ", source, flags=re.S)
    return re.sub(r"(?m)(^|\s)//[^\n]*", r"\1", source)


@dataclass
class ModuleMap:
    """The page's module graph under ``web_modules``.

    Attributes:
        urls: Every module URL path the page may load (``/page/...`` and ``/vendor/...``).
        bare: Bare specifier -> the URL path it resolves to.
        missing: Modules imported but not found (npm packages not installed), as
            ``(importer, specifier)``.
    """

    web_modules: Path
    urls: set[str] = field(default_factory=set)
    bare: dict[str, str] = field(default_factory=dict)
    missing: list[tuple[str, str]] = field(default_factory=list)

    @classmethod
    def build(cls, web_modules: Path) -> ModuleMap:
        graph = cls(web_modules)
        todo = [PAGE + ENTRY]
        while todo:
            url = todo.pop()
            if url in graph.urls:
                continue
            source = graph._source(url)
            if source is None:
                continue
            graph.urls.add(url)
            for spec in imports_of(source):
                target = graph._resolve(url, spec)
                if target is None:
                    graph.missing.append((url, spec))
                elif target not in graph.urls:
                    todo.append(target)
        return graph

    def _source(self, url: str) -> str | None:
        if url.startswith(PAGE):
            name = url[len(PAGE) :]
            return page_file(name) if name in page_module_names() else None
        path = vendor_path(self.web_modules, url[len(VENDOR) :])
        return None if path is None else path.read_text(encoding="utf-8")

    def _resolve(self, importer: str, spec: str) -> str | None:
        """The URL path ``spec`` imported by ``importer`` names, or None when it is nowhere."""
        relative = spec.startswith(("./", "../", "/"))
        target = (
            posixpath.normpath(posixpath.join(posixpath.dirname(importer), spec))
            if relative
            else _bare(spec)
        )
        if target is None or not self._exists(target):
            return None
        if not relative:
            self.bare[spec] = target
        return target

    def _exists(self, url: str) -> bool:
        if url.startswith(PAGE):
            return url[len(PAGE) :] in page_module_names()
        rel = url[len(VENDOR) :]
        return url.startswith(VENDOR) and vendor_path(self.web_modules, rel) is not None

    def import_map(self, token: str) -> str:
        """The page's ``<script type="importmap">`` body: every module with the token."""
        q = "?token=" + quote(token, safe="")
        imports = {spec: url + q for spec, url in sorted(self.bare.items())}
        imports |= {url: url + q for url in sorted(self.urls)}
        return json.dumps({"imports": imports}, indent=1)


def _bare(spec: str) -> str | None:
    """The URL path a bare specifier stands for (``BARE``), or None for an unknown one."""
    for key, value in BARE.items():
        if spec == key:
            return VENDOR + value
        if key.endswith("/") and spec.startswith(key):
            return VENDOR + value + spec[len(key) :]
    return None
