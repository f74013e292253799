"""Fails on any broken link in a built site (the researcher's guide): every href and src in
every HTML file must name a file that exists, and a #fragment an id (or name) in the page it
points to. External links (with a scheme) are not fetched: there is no network to check them.
Run: python3 scripts/check-guide-links.py DIR"""
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit


class Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links, self.ids = [], set()

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("id", "name") and v:
                self.ids.add(v)
            if k in ("href", "src") and v is not None:
                self.links.append(v)


def parse(path, cache={}):
    if path not in cache:
        p = Page()
        p.feed(path.read_text(errors="replace"))
        cache[path] = p
    return cache[path]


root = Path(sys.argv[1]).resolve()
pages = sorted(root.rglob("*.html"))
if not pages:
    sys.exit(f"{root}: no HTML pages")
broken = []
for page in pages:
    for link in parse(page).links:
        parts = urlsplit(link)
        if parts.scheme or link.startswith("//") or link.startswith("mailto:"):
            continue
        target = page if not parts.path else (page.parent / unquote(parts.path)).resolve()
        if target.is_dir():
            target = target / "index.html"
        if not target.exists():
            broken.append(f"{page.relative_to(root)}: {link} (no {target})")
        elif parts.fragment and target.suffix == ".html" \
                and unquote(parts.fragment) not in parse(target).ids:
            broken.append(f"{page.relative_to(root)}: {link} (no id '{parts.fragment}')")
for b in broken:
    print(b, file=sys.stderr)
print(f"{len(pages)} pages checked, {len(broken)} broken links")
sys.exit(1 if broken else 0)
