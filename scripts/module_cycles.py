#!/usr/bin/env python3
"""The top-level modules of a crate and their `crate::` imports form an acyclic graph.

    python3 scripts/module_cycles.py [SRC_DIR]        (default: hcmpc-train/src)

Each `.rs` file belongs to its top-level module (`src/foo.rs` and `src/foo/**` -> `foo`;
`lib.rs` and `main.rs` are the root and are left out). Every `crate::B` path in module A's
files is an edge A -> B: in `use` statements, in grouped forms (`use crate::{B, C::x}`), and
inline (`crate::B::f()`) anywhere in code. Comments (`//`, `/* */`, doc comments), string and
char literals are blanked out before the search, so a doc link is no dependency.

On a cycle: prints it (module names, one file:line per edge; one cycle per set of modules
that import each other) and exits 1. Otherwise prints the number of modules, edges and the
depth (the longest chain of imports) and exits 0.
"""
import re
import sys
from pathlib import Path

IDENT = r"[A-Za-z_][A-Za-z0-9_]*"


def strip(text: str) -> str:
    """Blank out comments and string/char literals, keeping newlines (so lines still count)."""
    out = []
    i, n = 0, len(text)
    depth = 0  # nested block comments
    while i < n:
        c = text[i]
        nxt = text[i + 1] if i + 1 < n else ""
        if depth:
            if c == "/" and nxt == "*":
                depth += 1
                out.append("  ")
                i += 2
            elif c == "*" and nxt == "/":
                depth -= 1
                out.append("  ")
                i += 2
            else:
                out.append("\n" if c == "\n" else " ")
                i += 1
            continue
        if c == "/" and nxt == "/":
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
            continue
        if c == "/" and nxt == "*":
            depth = 1
            out.append("  ")
            i += 2
            continue
        # Raw strings: r"..", r#".."#, br"..", also after an identifier character they are not.
        m = re.match(r'b?r(#*)"', text[i:i + 260])
        if m and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            hashes = m.group(1)
            end = text.find('"' + hashes, i + m.end())
            end = n if end < 0 else end + 1 + len(hashes)
            out.append("".join("\n" if ch == "\n" else " " for ch in text[i:end]))
            i = end
            continue
        if c == '"' or (c == "b" and nxt == '"' and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_"))):
            j = i + (2 if c == "b" else 1)
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            end = min(j + 1, n)
            out.append("".join("\n" if ch == "\n" else " " for ch in text[i:end]))
            i = end
            continue
        if c == "'":
            # A char literal ('x', '\n', '\u{..}'), not a lifetime ('a).
            m = re.match(r"'(\\u\{[0-9a-fA-F]+\}|\\.|[^\\'\n])'", text[i:i + 12])
            if m:
                out.append(" " * m.end())
                i += m.end()
                continue
        out.append(c)
        i += 1
    return "".join(out)


def module_of(src: Path, f: Path) -> str | None:
    rel = f.relative_to(src)
    if len(rel.parts) == 1:
        if rel.name in ("lib.rs", "main.rs"):
            return None
        return rel.stem
    return rel.parts[0]


def grouped(body: str) -> list[tuple[str, int]]:
    """Top-level names of a `{...}` use group with their offsets in `body`."""
    names = []
    depth = 0
    start = True
    for m in re.finditer(r"\{|\}|,|" + IDENT, body):
        t = m.group(0)
        if t == "{":
            depth += 1
            start = False
        elif t == "}":
            depth -= 1
        elif t == ",":
            if depth == 0:
                start = True
        elif start and depth == 0:
            names.append((t, m.start()))
            start = False
    return names


def edges_of(src: Path):
    """(from, to, file, line) for every `crate::` path in the crate's modules."""
    found = []
    for f in sorted(src.rglob("*.rs")):
        a = module_of(src, f)
        if a is None:
            continue
        code = strip(f.read_text(encoding="utf-8"))

        def line(pos: int) -> int:
            return code.count("\n", 0, pos) + 1

        for m in re.finditer(r"(?<![A-Za-z0-9_$])crate\s*::\s*", code):
            rest = m.end()
            if code.startswith("{", rest):
                depth, j = 0, rest
                while j < len(code):
                    if code[j] == "{":
                        depth += 1
                    elif code[j] == "}":
                        depth -= 1
                        if depth == 0:
                            break
                    j += 1
                body = code[rest + 1:j]
                for name, off in grouped(body):
                    found.append((a, name, f, line(rest + 1 + off)))
            else:
                mm = re.match(IDENT, code[rest:])
                if mm:
                    found.append((a, mm.group(0), f, line(rest)))
    return found


def main() -> int:
    src = Path(sys.argv[1] if len(sys.argv) > 1 else "hcmpc-train/src")
    if not src.is_dir():
        print(f"not a directory: {src}", file=sys.stderr)
        return 2
    modules = {m for f in src.rglob("*.rs") if (m := module_of(src, f)) is not None}
    where: dict[tuple[str, str], tuple[Path, int]] = {}
    for a, b, f, ln in edges_of(src):
        # `crate::self`/`crate::super` do not occur; names that are no module (a re-export at the
        # root, a macro) are no edge between modules.
        if a == b or b not in modules:
            continue
        where.setdefault((a, b), (f, ln))
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for a, b in where:
        graph[a].add(b)

    # Strongly connected components (Tarjan); each one with more than one module holds a cycle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    sccs: list[list[str]] = []

    def connect(m: str):
        index[m] = low[m] = len(index)
        stack.append(m)
        on.add(m)
        for b in sorted(graph[m]):
            if b not in index:
                connect(b)
                low[m] = min(low[m], low[b])
            elif b in on:
                low[m] = min(low[m], index[b])
        if low[m] == index[m]:
            comp = []
            while True:
                x = stack.pop()
                on.discard(x)
                comp.append(x)
                if x == m:
                    break
            sccs.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for m in sorted(modules):
        if m not in index:
            connect(m)

    cyclic = [c for c in sccs if len(c) > 1]
    if cyclic:
        for comp in sorted(cyclic):
            cyc = cycle_in(comp, graph)
            print("cycle: " + " -> ".join(cyc))
            if len(comp) > len(cyc) - 1:
                print(f"  (one of the cycles among {', '.join(comp)})")
            for a, b in zip(cyc, cyc[1:]):
                f, ln = where[(a, b)]
                print(f"  {a} -> {b}: {f}:{ln}")
        print(f"{len(cyclic)} import cycle(s) between top-level modules")
        return 1

    # Depth: levels of the longest import chain (a module importing nothing is level 1).
    level: dict[str, int] = {}

    def depth(m: str) -> int:
        if m not in level:
            level[m] = 1 + max((depth(b) for b in graph[m]), default=0)
        return level[m]

    levels = max((depth(m) for m in modules), default=0)
    print(f"acyclic: {len(modules)} modules, {len(where)} edges, depth {levels} "
          f"(levels of the longest import chain)")
    return 0


def cycle_in(comp: list[str], graph: dict[str, set[str]]) -> list[str]:
    """The shortest cycle through the component's first module (breadth-first), `[a, .., a]`."""
    inside = set(comp)
    start = comp[0]
    prev: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for m in frontier:
            for b in sorted(graph[m] & inside):
                if b == start:
                    path = [m]
                    while path[-1] != start:
                        path.append(prev[path[-1]])
                    return path[::-1] + [start]
                if b not in prev:
                    prev[b] = m
                    nxt.append(b)
        frontier = nxt
    raise AssertionError(f"no cycle through {start} in its component")


if __name__ == "__main__":
    sys.exit(main())
