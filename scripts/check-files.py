#!/usr/bin/env python3
"""Two rules on the workspace's Rust files.

No file holds more than 600 lines of code before its tests (comments and blank lines
aside), unless its first lines say why (`// size: ...`).

No two files import each other: within each crate, the files' `crate::`, `super::` and
`self::` paths (outside their tests) must form no cycle, so each file can be read knowing
only the files below it.

A module and the modules inside it (`lander/mod.rs` and `lander/physics.rs`) are one
family: a parent re-exports its children's types and a child uses its parent's, which is
how Rust lays out a domain, so those edges are not counted. Every other cycle is reported
with the files on it. Exits 1 on any.

`--self-test` checks the checker on a cycle it makes itself.
"""

import os
import re
import sys

PATH = re.compile(r"\b(crate|super|self)((?:::[A-Za-z_][A-Za-z0-9_]*)+)")
GROUP = re.compile(r"\b(crate|super|self)((?:::[A-Za-z_][A-Za-z0-9_]*)*)::\{([^;]*?)\}", re.S)
TESTS = re.compile(r"^#\[cfg\(test\)\]\s*\n(pub(\(crate\))? )?mod tests", re.M)


def modules(src):
    """Module path (a tuple) -> file, for one crate's `src/`."""
    out = {}
    for root, _, files in os.walk(src):
        for f in files:
            if not f.endswith(".rs"):
                continue
            rel = os.path.relpath(os.path.join(root, f), src)[:-3].split(os.sep)
            if rel[-1] in ("lib", "main", "mod"):
                rel = rel[:-1]
            out[tuple(rel)] = os.path.join(root, f)
    return out


def code_of(path):
    text = open(path, encoding="utf-8").read()
    m = TESTS.search(text)
    text = text[: m.start()] if m else text
    # Comments and doc links are not imports.
    return "\n".join(line.split("//")[0] for line in text.splitlines())


def resolve(mods, here, is_dir, head, rest):
    """The module file a path names: the longest prefix that is a module."""
    if head == "crate":
        base = ()
    else:
        # A file's own module is `here`; `super` of a mod.rs is its parent, as for any file.
        base = here if head == "self" else here[:-1]
    parts = [p for p in rest.split("::") if p]
    while parts and parts[0] == "super":
        base = base[:-1]
        parts.pop(0)
    full = base + tuple(parts)
    for n in range(len(full), -1, -1):
        if full[:n] in mods:
            return full[:n]
    return None


def edges_of(mods):
    edges = {m: set() for m in mods}
    for here, path in mods.items():
        is_dir = os.path.basename(path) in ("mod.rs", "lib.rs", "main.rs")
        code = code_of(path)
        refs = [(m.group(1), m.group(2)) for m in PATH.finditer(code)]
        for g in GROUP.finditer(code):
            for item in re.split(r",", g.group(3)):
                item = item.strip().split(" as ")[0].strip()
                item = re.sub(r"::\{.*", "", item)
                if item and item != "self":
                    refs.append((g.group(1), g.group(2) + "::" + item))
        for head, rest in refs:
            target = resolve(mods, here, is_dir, head, rest)
            if target is None or target == here:
                continue
            # Ancestors and descendants are one family.
            if target[: len(here)] == here or here[: len(target)] == target:
                continue
            edges[here].add(target)
    return edges


def cycles(edges):
    """Strongly connected components of more than one file (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def crate_dirs(root):
    dirs = [os.path.join(root, "src")]
    crates = os.path.join(root, "crates")
    if os.path.isdir(crates):
        dirs += sorted(os.path.join(crates, c, "src") for c in os.listdir(crates))
    dirs.append(os.path.join(root, "python", "src"))
    return [d for d in dirs if os.path.isdir(d)]


def check(root):
    found = []
    for src in crate_dirs(root):
        mods = modules(src)
        for comp in cycles(edges_of(mods)):
            found.append((src, [os.path.relpath(mods[m], root) for m in comp]))
    return found


MAX_CODE = 600


def too_long(root):
    out = []
    for src in crate_dirs(root):
        for path in modules(src).values():
            text = open(path, encoding="utf-8").read()
            if "// size:" in "\n".join(text.splitlines()[:20]):
                continue
            lines = [l.strip() for l in code_of(path).splitlines()]
            n = sum(1 for l in lines if l)
            if n > MAX_CODE:
                out.append((os.path.relpath(path, root), n))
    return out


def self_test():
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        os.makedirs(os.path.join(d, "src"))
        files = {
            "lib.rs": "mod a;\nmod b;\nmod c;\n",
            "a.rs": "use crate::b::B;\npub struct A;\n",
            "b.rs": "use super::a::A;\npub struct B;\n#[cfg(test)]\nmod tests { use crate::c::C; }\n",
            "c.rs": "use crate::{a::A, b::B};\npub struct C;\n",
        }
        for name, text in files.items():
            open(os.path.join(d, "src", name), "w").write(text)
        found = check(d)
        assert [f for _, f in found] == [["src/a.rs", "src/b.rs"]], found
    print("self-test: the checker finds a two-file cycle and ignores tests and grouped imports")


def main():
    if "--self-test" in sys.argv:
        self_test()
        return 0
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    found = check(root)
    for src, files in found:
        print("files that import each other: " + ", ".join(files), file=sys.stderr)
    long = too_long(root)
    for path, n in long:
        print(f"{path}: {n} lines of code before its tests (at most {MAX_CODE})", file=sys.stderr)
    if found or long:
        return 1
    print(f"no two files import each other; no file over {MAX_CODE} lines of code before its tests")
    return 0


if __name__ == "__main__":
    sys.exit(main())
