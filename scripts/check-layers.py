#!/usr/bin/env python3
"""The layer rule, checked on the crate graph `cargo metadata` reports.

Each workspace crate may depend (normally, for its build, or for its tests) only on the
workspace crates listed for it below: the architecture's arrows, sim <- agent <- episode
(pilots and the one step) <- study / experiments <- game <- web, with the CLI on top. A
crate's tests may enable a feature of a crate it already depends on (`fixtures`,
`track-assets`), never reach a crate above it. Besides the edges, what each build must
not pull in, anywhere in its dependency tree: the scenes, the learner, the episode and the
study stay free of rendering, browser and server crates, and the Python package builds
without the receiver, the CLI and the plotting crates.

Exits 1, naming every broken rule; prints the graph it checked otherwise.
"""

import json
import subprocess
import sys

ALLOWED = {
    "sa-sim": set(),
    "sa-agent": {"sa-sim"},
    "sa-episode": {"sa-sim", "sa-agent"},
    "sa-gym": {"sa-sim", "sa-agent", "sa-episode"},
    "sa-stats": set(),
    "sa-study": {"sa-sim", "sa-agent", "sa-episode", "sa-stats"},
    "sa-experiments": {"sa-sim", "sa-agent", "sa-episode", "sa-stats"},
    "sa-render": {"sa-sim"},
    "sa-figures": {"sa-sim", "sa-agent", "sa-episode", "sa-stats", "sa-study", "sa-experiments"},
    "sa-receiver": {"sa-sim", "sa-study"},
    "sa-game": {"sa-sim", "sa-agent", "sa-episode", "sa-study", "sa-experiments", "sa-render"},
    "sa-web": {
        "sa-sim", "sa-agent", "sa-episode", "sa-study", "sa-experiments", "sa-render", "sa-game",
    },
    # The `sa` command line (native) and the page's entry point (wasm32), with the tests and
    # benchmarks that span the layers.
    "shared-autonomy": {
        "sa-sim", "sa-agent", "sa-episode", "sa-gym", "sa-stats", "sa-study", "sa-experiments",
        "sa-figures", "sa-render", "sa-game", "sa-receiver", "sa-web",
    },
    # The Python package: Gymnasium's envs, rendering and the experiments' runs.
    "shared-autonomy-py": {"sa-sim", "sa-agent", "sa-episode", "sa-gym", "sa-render", "sa-experiments"},
}

# (js-sys and wasm-bindgen are allowed: getrandom reaches the browser's entropy through them.)
PURE = {"wgpu", "web-sys", "wasm-bindgen-futures", "mio", "httparse", "plotters", "clap", "pyo3"}
FORBIDDEN = {
    "sa-sim": PURE,
    "sa-agent": PURE,
    "sa-episode": PURE,
    "sa-gym": PURE,
    "sa-stats": PURE,
    "sa-study": PURE,
    "sa-experiments": PURE,
    "shared-autonomy-py": {"sa-receiver", "sa-figures", "shared-autonomy", "plotters", "mio", "clap"},
}


def metadata():
    out = subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--locked"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out)


def check(meta):
    """The edges found and the rules broken."""
    members = set(meta["workspace_members"])
    by_id = {p["id"]: p for p in meta["packages"]}
    names = {by_id[m]["name"] for m in members}
    problems = []
    for name in sorted(names - set(ALLOWED)):
        problems.append(f"{name}: a workspace crate with no place in the layers (add it to ALLOWED)")
    for name in sorted(set(ALLOWED) - names):
        problems.append(f"{name}: listed in ALLOWED but not in the workspace")

    edges = {}
    for m in members:
        pkg = by_id[m]
        deps = {d["name"] for d in pkg["dependencies"] if d["name"] in names}
        edges[pkg["name"]] = deps
        for d in sorted(deps - ALLOWED.get(pkg["name"], set()) - {pkg["name"]}):
            problems.append(f"{pkg['name']} -> {d}: not an allowed edge")

    # Whole dependency trees, from the resolved graph (every target, every feature in use).
    nodes = {n["id"]: n for n in meta["resolve"]["nodes"]}

    def closure(pid):
        seen, todo = set(), [pid]
        while todo:
            for dep in nodes[todo.pop()]["deps"]:
                if dep["pkg"] not in seen:
                    seen.add(dep["pkg"])
                    todo.append(dep["pkg"])
        return {by_id[p]["name"] for p in seen}

    for m in members:
        name = by_id[m]["name"]
        # Only what builds the crate itself: dev-dependencies are the tests' business.
        normal = {
            d["pkg"]
            for d in nodes[m]["deps"]
            if any(k["kind"] in (None, "build") for k in d["dep_kinds"])
        }
        tree = set()
        for pid in normal:
            tree |= {by_id[pid]["name"]} | closure(pid)
        for bad in sorted(tree & FORBIDDEN.get(name, set())):
            problems.append(f"{name} pulls in {bad}")

    return edges, problems


def self_test(meta):
    """A forbidden edge planted in the real graph must be reported."""
    by_name = {p["name"]: p for p in meta["packages"]}
    by_name["sa-sim"]["dependencies"].append({"name": "sa-game"})
    _, problems = check(meta)
    assert "sa-sim -> sa-game: not an allowed edge" in problems, problems
    print("self-test: a planted edge sa-sim -> sa-game is refused")


def main():
    meta = metadata()
    if "--self-test" in sys.argv:
        self_test(meta)
        return 0
    edges, problems = check(meta)
    for name in sorted(edges):
        print(f"{name} -> {', '.join(sorted(edges[name])) or '(none)'}")
    if problems:
        print("\nthe layer rule is broken:", file=sys.stderr)
        for p in problems:
            print(f"  {p}", file=sys.stderr)
        return 1
    print(f"\n{len(edges)} crates, every edge allowed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
