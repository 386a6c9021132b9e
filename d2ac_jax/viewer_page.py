"""brax's HTML viewer as one self-contained page: ``viewer_html(sys, states, height) -> str``.

brax's ``html.render`` writes a page whose template fetches its scripts from
CDNs: two classic scripts (es-module-shims, pako) and, through an import map,
the ES modules three.js, three's OrbitControls, lil-gui and brax's
``viewer.js``, which imports its siblings ``animator.js``, ``selector.js`` and
``system.js`` relative to itself. Offline that page shows its title only.

Here brax renders the page (its system + trajectory JSON, its template) and
each CDN reference is substituted for the copy vendored in
``d2ac_jax/viewer_assets/`` (origins, versions and licences in its README):

- the classic scripts are inlined, in the template's order;
- every ES module becomes a ``data:text/javascript;base64,...`` URL in the
  page's import map, keyed by the specifier its importers use. Browsers
  refuse module scripts from ``file://`` URLs but run ``data:`` modules; a
  ``data:`` URL has no path, so ``./animator.js`` cannot resolve against it:
  brax's relative imports are renamed to the import-map names
  ``brax-viewer/animator.js`` etc. (the one change made to vendored code;
  the files on disk stay as shipped);
- the favicon link (``/favicon.ico``, absent next to a saved page) is dropped.

The page (about 1.8 MB plus the trajectory; base64 costs a third over the
1.3 MB of modules) opens from ``file://`` with no network (checked in headless
Chromium: tests/test_render.py; import maps and ``data:`` modules are also
Firefox's and Safari's, and es-module-shims stands in where import maps are
missing), and carries the bundled components' licence texts in a comment at the top of its
``<head>``. A brax whose template names other versions than those vendored is
refused with a one-line ``ViewerPageError``.
"""

from __future__ import annotations

import base64
import json
import re
from importlib import resources

# What brax 0.14.2's template fetches, as the ends of its URLs (the CDN host in front may vary).
BRAX_VERSION = "0.14.2"
CLASSIC_SCRIPTS = {  # <script src> URL ending -> vendored file, inlined in the template's order
    "es-module-shims@1.6.3/dist/es-module-shims.js": "es-module-shims-1.6.3/es-module-shims.js",
    "pako@2.1.0/dist/pako.min.js": "pako-2.1.0/pako.min.js",
}
BRAX_IMPORT_MAP = {  # the template's import map: specifier -> URL ending
    "three": "three@0.150.1/build/three.module.js",
    "three/addons/": "three@0.150.1/examples/jsm/",
    "lilgui": "lil-gui@0.18.0/+esm",
    "viewer": f"brax@v{BRAX_VERSION}/brax/visualizer/js/viewer.js",
}
# The page's import map: every ES module the viewer loads, by the specifier that loads it.
# lil-gui's "+esm" on jsDelivr is its ES-module build, minified: dist/lil-gui.esm.min.js.
SIBLING_PREFIX = "brax-viewer/"  # what brax's "./X.js" imports are renamed to
MODULES = {
    "three": "three-0.150.1/three.module.js",
    "three/addons/controls/OrbitControls.js": "three-0.150.1/OrbitControls.js",
    "lilgui": "lil-gui-0.18.0/lil-gui.esm.min.js",
    "viewer": f"brax-{BRAX_VERSION}/viewer.js",
    SIBLING_PREFIX + "animator.js": f"brax-{BRAX_VERSION}/animator.js",
    SIBLING_PREFIX + "selector.js": f"brax-{BRAX_VERSION}/selector.js",
    SIBLING_PREFIX + "system.js": f"brax-{BRAX_VERSION}/system.js",
}
LICENCES = [  # (component, SPDX licence, licence files) for the page's notice
    ("es-module-shims 1.6.3", "MIT", ["es-module-shims-1.6.3/LICENSE"]),
    ("pako 2.1.0", "MIT AND Zlib", ["pako-2.1.0/LICENSE", "pako-2.1.0/LICENSE.zlib"]),
    ("three.js 0.150.1 (three.module.js, examples/jsm/controls/OrbitControls.js)", "MIT",
     ["three-0.150.1/LICENSE"]),
    ("lil-gui 0.18.0", "MIT", ["lil-gui-0.18.0/LICENSE.md"]),
    (f"brax {BRAX_VERSION} viewer (brax/visualizer/js/*.js; viewer.js's relative imports renamed to "
     f"import-map names)", "Apache-2.0", [f"brax-{BRAX_VERSION}/LICENSE"]),
]

# An import/export's module specifier: `from "x"`, `import "x"`, `import("x")`.
SPECIFIER = re.compile(r"""(?<![\w$.])(?:from\s*|import\s*(?:\(\s*)?)(["'])([^"'\s]+)\1""")
SCRIPT_SRC = re.compile(r'<script\b[^>]*\bsrc="([^"]*)"[^>]*>\s*</script>')
IMPORT_MAP = re.compile(r'<script type="importmap">(.*?)</script>', re.S)
FAVICON = re.compile(r'\s*<link rel="shortcut icon"[^>]*>')


class ViewerPageError(ValueError):
    """brax's page is not the one the vendored scripts were chosen for; reported in one line."""


def asset(name: str) -> str:
    """The text of vendored file ``name`` (a path under ``d2ac_jax/viewer_assets/``)."""
    return (resources.files("d2ac_jax") / "viewer_assets" / name).read_text(encoding="utf-8")


def module_source(specifier: str) -> str:
    """The JS the page's import map gives for ``specifier``: the vendored module, brax's relative
    imports renamed to ``brax-viewer/<file>``."""
    text = asset(MODULES[specifier])
    if specifier == "viewer" or specifier.startswith(SIBLING_PREFIX):
        text = SPECIFIER.sub(lambda m: m.group(0).replace(m.group(1) + "./", m.group(1) + SIBLING_PREFIX, 1), text)
    return text


def specifiers(js: str) -> list[str]:
    """The module specifiers of ``js``'s static and dynamic imports and re-exports, in order."""
    return [m.group(2) for m in SPECIFIER.finditer(js)]


def import_map() -> dict:
    """``{"imports": {specifier: data: URL}}`` of every module in ``MODULES``."""
    return {"imports": {spec: "data:text/javascript;base64," + base64.b64encode(module_source(spec).encode()).decode()
                        for spec in MODULES}}


def _ends(url: str, want: str) -> bool:
    return url.endswith("/" + want)


def _raw_text(text: str, what: str) -> str:
    # Inside <script> (or a comment) these would end it early or change how the HTML parser reads on.
    for bad in ("</script", "<!--", "-->", "--!>"):
        if bad in text.lower():
            raise ViewerPageError(f"{what} holds {bad!r} and cannot be inlined as it is")
    return text


def licence_comment() -> str:
    """An HTML comment naming the bundled components and holding their licence texts."""
    parts = ["This page bundles third-party code, each part under its own licence (texts follow; "
             "sources and versions: d2ac_jax/viewer_assets/README.md):"]
    parts += [f"  - {name}: {spdx}" for name, spdx, _ in LICENCES]
    for name, _, files in LICENCES:
        for f in files:
            parts += ["", f"==== {name}: {f.split('/')[-1]} ====", asset(f).strip()]
    return "<!--\n" + _raw_text("\n".join(parts), "a licence text") + "\n-->"


def self_contained(page: str) -> str:
    """brax's viewer page ``page`` with every CDN script replaced by its vendored copy."""
    def inline(m):
        url = m.group(1)
        file = next((f for tail, f in CLASSIC_SCRIPTS.items() if _ends(url, tail)), None)
        if file is None:
            raise ViewerPageError(f"brax's viewer page loads {url}, which d2ac_jax/viewer_assets/ does not "
                                  f"vendor (it holds {', '.join(CLASSIC_SCRIPTS)})")
        return "<script>\n" + _raw_text(asset(file), file) + "\n</script>"

    maps = IMPORT_MAP.findall(page)
    if len(maps) != 1:
        raise ViewerPageError(f"brax's viewer page has {len(maps)} import maps, d2ac_jax expects one")
    theirs = json.loads(maps[0])["imports"]
    for spec in sorted(theirs.keys() | BRAX_IMPORT_MAP.keys()):
        if not _ends(theirs.get(spec, ""), BRAX_IMPORT_MAP.get(spec, "\0")):
            raise ViewerPageError(f"brax's viewer page imports {spec!r} from {theirs.get(spec, 'nowhere')}, "
                                  f"d2ac_jax/viewer_assets/ vendors {BRAX_IMPORT_MAP.get(spec, 'nothing')} for it")
    ours = '<script type="importmap">\n' + json.dumps(import_map(), indent=2) + "\n</script>"
    page = IMPORT_MAP.sub(lambda _: ours, page)
    page = SCRIPT_SRC.sub(inline, page)
    page = FAVICON.sub("", page, count=1)
    return page.replace("<head>", "<head>\n" + licence_comment(), 1)


def viewer_html(sys, states, height: int | str = "85vh") -> str:
    """The self-contained viewer page of brax System ``sys`` playing ``states`` (one per ``sys.opt.timestep``).

    ``height``: the viewer's CSS height (a length such as ``"85vh"``); the
    viewer is the window's full width.
    """
    import brax
    from brax.io import html

    if brax.__version__ != BRAX_VERSION:
        raise ViewerPageError(f"brax {brax.__version__} is installed; d2ac_jax/viewer_assets/ vendors the viewer "
                              f"scripts of brax {BRAX_VERSION}")
    return self_contained(html.render(sys, states, height=height, colab=False))
