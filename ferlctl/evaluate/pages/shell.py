"""The page shell: one self-contained HTML document (no network), its content policy, the shared style, and the
flags the browser tests read from <body>."""

from __future__ import annotations

import html

#: nothing may be fetched: images only as data: URIs, styles and scripts only inline
CONTENT_POLICY = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'"

STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5rem auto; padding: 0 1rem; color: #222; max-width: 1320px; }
h2 { margin-top: 2rem; border-bottom: 1px solid #ddd; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; font-size: 0.85rem; margin: 0.5rem 0 1rem; }
td, th { border: 1px solid #ccc; padding: 0.25rem 0.5rem; vertical-align: top; }
th { max-width: 11rem; }
table.numbers td { text-align: right; white-space: nowrap; } table.numbers td:first-child { text-align: left; }
table.facts td { text-align: left; } code { white-space: nowrap; } code.hash { font-size: 0.75rem; }
table.facts code { white-space: normal; overflow-wrap: anywhere; }
figure { margin: 0.5rem 0; } .row { display: flex; flex-wrap: wrap; gap: 1rem; } .row figure { flex: 1 1 600px; }
img { max-width: 100%; } figcaption, .note { font-size: 0.9rem; color: #555; }
.bad { color: #b00020; font-weight: 600; } .good { color: #1b7a1b; } td .bad, td .good { white-space: normal; }
.tag { font-size: 0.75rem; background: #eef; border-radius: 3px; padding: 0 0.3rem; }
.warning { border: 2px solid #b00020; background: #fff3f3; padding: 0.5rem 1rem; margin: 1rem 0; }
#view3d { width: 100%; height: 760px; border: 1px solid #ccc; cursor: grab; touch-action: none; display: block; }
.controls { display: flex; flex-wrap: wrap; gap: 1rem; align-items: center; margin: 0.5rem 0; font-size: 0.9rem; }
.bar { display: inline-block; width: 220px; height: 14px; vertical-align: middle; border: 1px solid #999; }
"""

#: counts script errors and blocked requests as they happen (before the body exists)
_WATCH = """
var errors = 0, blocked = 0;
window.addEventListener("error", function () {
  errors += 1;
  if (document.body) document.body.setAttribute("data-errors", String(errors));
}, true);
document.addEventListener("securitypolicyviolation", function () {
  blocked += 1;
  if (document.body) document.body.setAttribute("data-blocked", String(blocked));
});
"""

#: after load: the counts, the figures that decoded, and the tables wider than their box (a sideways scroll)
_LOADED = """
window.addEventListener("load", function () {
  document.body.setAttribute("data-errors", String(errors));
  document.body.setAttribute("data-blocked", String(blocked));
  var images = Array.prototype.slice.call(document.images);
  var ok = images.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute("data-figures-loaded", String(ok));
  var boxes = Array.prototype.slice.call(document.querySelectorAll(".scroll"));
  var wide = boxes.filter(function (b) { return b.scrollWidth > b.clientWidth; });
  document.body.setAttribute("data-wide-tables", wide.map(function (b) {
    return String(boxes.indexOf(b)) + ":" + b.scrollWidth + ">" + b.clientWidth;
  }).join(" "));
  document.body.setAttribute("data-page-width", document.documentElement.scrollWidth + "/" + window.innerWidth);
});
"""


def page(title: str, body: str, *, figures: int, kind: str | None = None) -> str:
    """A self-contained page around ``body`` (trusted HTML) with ``figures`` embedded images expected; ``kind``
    names the artefact in the head (``ferlctl.artefacts.artefact_kind`` reads it, so a rerun may replace it)."""
    named = f'\n<meta name="ferlctl-artefact" content="{html.escape(kind)}">' if kind else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">{named}
<meta http-equiv="Content-Security-Policy"
 content="{CONTENT_POLICY}">
<title>{html.escape(title)}</title>
<script>{_WATCH}</script>
<style>{STYLE}</style></head>
<body data-figures-expected="{figures}">
{body}
<script>{_LOADED}</script>
</body></html>
"""
