"""The page's module graph: every module it imports is found and named with the token in the
import map, and nothing of the npm packages is served beyond their JavaScript modules."""

from __future__ import annotations

import json
from pathlib import Path

from affordgrasp.console._modules import ModuleMap, imports_of, vendor_path
from affordgrasp.console._server import WEB_MODULES


def test_every_module_the_page_imports_is_in_its_import_map_with_the_token() -> None:
    graph = ModuleMap.build(WEB_MODULES)
    assert graph.missing == [], "make install (npm ci --prefix web) fills web/node_modules"
    imports = json.loads(graph.import_map("t/k"))["imports"]
    # three.module.js imports ./three.core.js: reached by the walk, not named by any page.
    assert (
        imports["/vendor/three/build/three.core.js"]
        == "/vendor/three/build/three.core.js?token=t%2Fk"
    )
    assert imports["three"] == "/vendor/three/build/three.module.js?token=t%2Fk"
    assert "/page/console.js" in imports
    assert all(v.endswith("?token=t%2Fk") for v in imports.values())


def test_imports_are_read_from_statements_not_from_comments_or_strings() -> None:
    source = """
import * as THREE from 'three';
import { A,
  B } from "./a.js";
export { C } from '../c.js';
import './side-effect.js';
if (emulate) { const { XRDevice } = await import('iwer'); }
// import { D } from './commented.js';
/* import E from './blocked.js'; */
const url = 'http://example.org/x.js'; const s = "import nothing from './no.js'";
"""
    assert imports_of(source) == ["three", "./a.js", "../c.js", "./side-effect.js", "iwer"]


def test_only_the_served_folders_javascript_is_served(tmp_path: Path) -> None:
    three = tmp_path / "three"
    (three / "build").mkdir(parents=True)
    (three / "build" / "three.module.js").write_text("export {};")
    (three / "package.json").write_text("{}")
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "x.js").write_text("")
    assert (
        vendor_path(tmp_path, "three/build/three.module.js") == three / "build" / "three.module.js"
    )
    assert vendor_path(tmp_path, "three/package.json") is None
    assert vendor_path(tmp_path, "three/build/../package.json") is None
    assert vendor_path(tmp_path, "three/build/../../secret/x.js") is None
    assert vendor_path(tmp_path, "secret/x.js") is None
    assert vendor_path(tmp_path, "three/build/missing.js") is None
