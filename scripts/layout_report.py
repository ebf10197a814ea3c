#!/usr/bin/env python3
"""Prints the layout figures of the source tree: the largest source files, the longest functions,
folder-level include cycles and the README's length.

Usage: scripts/layout_report.py [--json] [--max-function-lines N]
With --max-function-lines N it exits 1 when a function is longer than N lines or a folder-level
include cycle exists, so CI can hold the line.

Functions are found by brace matching on the source with comments and literals blanked: a brace
block is a function body when the text before it ends in a parameter list (optionally followed by
qualifiers, a trailing return type or a constructor's initialiser list) and every block around it
is a namespace, class, struct or extern block. Lambdas count towards the function that holds them.
"""
import json
import os
import re
import subprocess
import sys
from collections import defaultdict

SOURCE_DIRS = ("client", "server", "common", "tests")
SOURCE_EXT = (".cc", ".h")
CONTROL = re.compile(r"\b(if|for|while|switch|catch|do|else|try)\s*$")
SCOPE = re.compile(r"\b(namespace|class|struct|union|enum|extern)\b")


def tracked_sources(root):
    out = subprocess.run(["git", "ls-files", *SOURCE_DIRS], cwd=root, capture_output=True,
                         text=True, check=True).stdout.split()
    untracked = subprocess.run(["git", "ls-files", "--others", "--exclude-standard", *SOURCE_DIRS],
                               cwd=root, capture_output=True, text=True, check=True).stdout.split()
    return sorted(f for f in set(out + untracked)
                  if f.endswith(SOURCE_EXT) and os.path.exists(os.path.join(root, f)))


def blank_comments_and_literals(text):
    """Replaces comments, string and character literals by spaces, keeping newlines."""
    text = re.sub(r"(?<=[0-9A-Fa-f])'(?=[0-9A-Fa-f])", "", text)  # digit separators: 1'000
    out = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif text.startswith('R"', i):
            m = re.match(r'R"([^(]*)\(', text[i:])
            end = text.find(")" + m.group(1) + '"', i) if m else -1
            j = n if end < 0 else end + len(m.group(1)) + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif c in "\"'":
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == "\\" else 1
            j = min(j + 1, n)
            out.append(c + " " * (j - i - 2) + c if j - i >= 2 else text[i:j])
            i = j
        else:
            out.append(c)
            i += 1
    return "".join(out)


def functions(path):
    """Yields (name, first line, line count) of every function body in the file."""
    text = blank_comments_and_literals(open(path, encoding="utf-8", errors="replace").read())
    text = re.sub(r"^\s*#.*$", "", text, flags=re.M)  # preprocessor lines
    stack = []  # per open brace: "scope", "function", or "other"
    last_stop = 0  # index just after the previous ';', '{' or '}'
    in_function = 0
    for i, c in enumerate(text):
        if c == "{":
            head = text[last_stop:i].strip()
            kind = "other"
            if in_function == 0:
                if SCOPE.search(head) and ")" not in head.split("{")[-1][-1:]:
                    kind = "scope" if not re.search(r"\)\s*(const|override|final|noexcept|\s)*$",
                                                     head) else "function"
                elif re.search(r"\)\s*(const|override|final|noexcept|mutable|&|&&|\s)*"
                               r"(->\s*[\w:<>,\s\*&]+)?$", head) or \
                        re.search(r"\)\s*:\s*[\w:]+\s*[({]", head) or \
                        re.search(r"\)\s*:.*[)}]\s*$", head, flags=re.S):
                    name_part = head.split("(")[0]
                    if not CONTROL.search(name_part) and not name_part.rstrip().endswith("]") \
                            and "=" not in name_part:
                        kind = "function"
            if kind == "function":
                in_function += 1
                name = re.findall(r"[\w:~]+(?:operator\S*)?", head.split("(")[0])
                stack.append((kind, name[-1] if name else "?", text.count("\n", 0, i) + 1))
            else:
                if in_function:
                    in_function += 1
                stack.append((kind, None, None))
            last_stop = i + 1
        elif c == "}":
            if stack:
                kind, name, start = stack.pop()
                if in_function:
                    in_function -= 1
                if kind == "function":
                    yield name, start, text.count("\n", 0, i) + 1 - start + 1
            last_stop = i + 1
        elif c == ";":
            last_stop = i + 1


def folder_include_graph(root, files):
    graph = defaultdict(set)
    for f in files:
        src = os.path.dirname(f)
        for line in open(os.path.join(root, f), encoding="utf-8", errors="replace"):
            m = re.match(r'\s*#\s*include\s+"([^"]+)"', line)
            if not m or "/" not in m.group(1):
                continue
            dst = os.path.dirname(m.group(1))
            if dst != src and os.path.isdir(os.path.join(root, dst)):
                graph[src].add(dst)
    return graph


def cycles(graph):
    """Strongly connected components of more than one folder (Tarjan)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    nodes = set(graph) | {d for ds in graph.values() for d in ds}

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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

    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return out


def main():
    root = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True,
                          check=True).stdout.strip()
    args = sys.argv[1:]
    limit = int(args[args.index("--max-function-lines") + 1]) if "--max-function-lines" in args \
        else None
    files = tracked_sources(root)
    sizes = sorted(((sum(1 for _ in open(os.path.join(root, f), encoding="utf-8",
                                         errors="replace")), f) for f in files), reverse=True)
    funcs = sorted(((n, f"{f}:{start} {name}") for f in files
                    for name, start, n in functions(os.path.join(root, f))), reverse=True)
    found_cycles = cycles(folder_include_graph(root, files))
    readme = os.path.join(root, "README.md")
    readme_lines = sum(1 for _ in open(readme)) if os.path.exists(readme) else 0
    figures = {
        "largest_source_file_lines": sizes[0][0] if sizes else 0,
        "longest_function_lines": funcs[0][0] if funcs else 0,
        "functions_over_100_lines": sum(1 for n, _ in funcs if n > 100),
        "folder_include_cycles": len(found_cycles),
        "readme_lines": readme_lines,
    }
    if "--json" in args:
        print(json.dumps(figures))
    else:
        print("largest source files:")
        for n, f in sizes[:5]:
            print(f"  {n:5d}  {f}")
        print("longest functions:")
        for n, where in funcs[:12]:
            print(f"  {n:5d}  {where}")
        print("folder-level include cycles:", found_cycles or "none")
        for k, v in figures.items():
            print(f"{k}: {v}")
    failed = limit is not None and ((funcs and funcs[0][0] > limit) or found_cycles)
    if failed:
        over = [where for n, where in funcs if n > limit]
        print(f"layout_report: {len(over)} function(s) over {limit} lines: " + ", ".join(over),
              file=sys.stderr)
        if found_cycles:
            print(f"layout_report: folder include cycles: {found_cycles}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
