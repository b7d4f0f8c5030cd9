#!/usr/bin/env python3
"""Import cycles between the modules of each workspace crate (ARCHITECTURE.md: none allowed).

A module is a source file (`a/b.rs` or `a/b/mod.rs` is `a::b`). An edge `m -> n` is any path in
`m`'s non-test code that names `n` or an item inside it: `crate::n::..`, `super::..`,
`self::..` resolved against `m`. Parents naming their own children (`mod x;`, `x::f()`) are edges
too, so a child that reaches back to its parent closes a cycle. Exit 1 and print each cycle
when there is one.

Usage: scripts/module-cycles.py [CRATE_SRC_DIR ...]   (default: every workspace crate's src/,
and each binary folder under src/bin/)
"""
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def strip_tests(text: str) -> str:
    """Drops `#[cfg(test)] mod x { ... }` blocks and comments."""
    text = re.sub(r"//[^\n]*", "", text)
    out, i = [], 0
    for m in re.finditer(r"#\[cfg\(test\)\]\s*(pub(\([^)]*\))?\s+)?mod\s+\w+\s*\{", text):
        if m.start() < i:
            continue
        out.append(text[i:m.start()])
        depth, j = 1, m.end()
        while j < len(text) and depth:
            depth += {"{": 1, "}": -1}.get(text[j], 0)
            j += 1
        i = j
    out.append(text[i:])
    return "".join(out)


def modules(src: Path, root_file: Path):
    """Module path (tuple) -> file, for the crate rooted at `root_file`."""
    mods = {(): root_file}
    base = root_file.parent
    for f in base.rglob("*.rs"):
        if f == root_file:
            continue
        rel = f.relative_to(base)
        if rel.parts[0] == "bin" and base == src:
            continue
        parts = list(rel.with_suffix("").parts)
        if parts[-1] == "mod":
            parts.pop()
        mods[tuple(parts)] = f
    return mods


def resolve(path, mods):
    """The longest module prefix of `path` that is a module."""
    for k in range(len(path), -1, -1):
        if tuple(path[:k]) in mods:
            return tuple(path[:k])
    return ()


def absolute(m, path):
    """`crate::a::b`, `super::x`, `self::y` as seen from module `m` → an absolute path list."""
    segs = path.split("::")
    if segs[0] == "crate":
        return segs[1:]
    cur = list(m)
    while segs and segs[0] in ("super", "self"):
        if segs[0] == "super":
            cur = cur[:-1]
        segs = segs[1:]
    return cur + segs


def edges(mods):
    g = {m: set() for m in mods}
    for m, f in mods.items():
        # Re-exports (`pub use child::Item;`) are a module's facade, not its use of another.
        text = re.sub(r"^\s*pub(\([^)]*\))?\s+use\s[^;]*;", "", strip_tests(f.read_text()),
                      flags=re.M)
        # use-trees: expand `use a::{b, c::d}` roughly by taking every path token
        for p in re.finditer(r"\b((?:crate|super|self)(?:::\w+)+)", text):
            path = absolute(m, p.group(1))
            target = resolve(path, mods)
            if target != m and not (len(target) < len(m) and m[: len(target)] == target and
                                    len(path) == len(target)):
                g[m].add(target)
        # brace groups after a path: `use crate::a::{b, c}` -> a::b, a::c
        for p in re.finditer(r"\b((?:crate|super|self)(?:::\w+)*)::\{([^}]*)\}", text):
            path = absolute(m, p.group(1))
            for item in p.group(2).split(","):
                item = item.strip().split("::")[0].split(" as ")[0].strip()
                if not item or item == "self":
                    continue
                target = resolve(path + [item], mods)
                if target != m and target != tuple(path):
                    g[m].add(target)
        # a parent calling into a child by name: `child::f`
        for child in [k for k in mods if len(k) == len(m) + 1 and k[: len(m)] == m]:
            if re.search(r"(?<![:\w])" + child[-1] + r"::\w", text):
                g[m].add(child)
    # Naming an ancestor module only as a path prefix (crate::a::b where a is the parent of m)
    # is an edge to the item's module, already resolved above.
    return g


def cycles(g):
    index, low, stack, on, out, n = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in g[v]:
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
                out.append(comp)

    sys.setrecursionlimit(10000)
    for v in g:
        if v not in index:
            visit(v)
    return out


def roots():
    for toml in sorted(ROOT.glob("*/Cargo.toml")):
        src = toml.parent / "src"
        if (src / "lib.rs").exists():
            yield src, src / "lib.rs"
        if (src / "main.rs").exists():
            yield src, src / "main.rs"
        for b in sorted((src / "bin").glob("*/main.rs")) if (src / "bin").exists() else []:
            yield b.parent, b


def main():
    bad = 0
    for src, root_file in roots():
        mods = modules(src, root_file)
        if root_file.name == "main.rs" and root_file.parent == src:
            mods = {(): root_file, **{k: v for k, v in mods.items() if k and
                    re.search(r"\bmod\s+" + k[0] + r"\b", root_file.read_text())}}
            lib = src / "lib.rs"
            if lib.exists():
                mods = {k: v for k, v in mods.items() if k == () or
                        not re.search(r"\bmod\s+" + k[0] + r"\b", lib.read_text())}
        for comp in cycles(edges(mods)):
            bad += 1
            names = sorted("::".join(c) or "(root)" for c in comp)
            print(f"{root_file.relative_to(ROOT)}: cycle between {', '.join(names)}")
    if bad:
        sys.exit(1)
    print("no module import cycles")


if __name__ == "__main__":
    main()
