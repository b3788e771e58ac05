#!/usr/bin/python3
"""The docs say what the code does: every relative link and anchor in the
Markdown pages resolves, every repository path they name exists, and every
function they name in backticks, `name()`, is defined in the code (in the
file they name beside it, when they name one on the same line). The last
line is 'docs: N passed, M failed'."""
import glob
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PAGES = sorted(glob.glob(os.path.join(ROOT, "docs", "*.md")) +
               glob.glob(os.path.join(ROOT, "docs", "templates", "*.md")) +
               [os.path.join(ROOT, "README.md"), os.path.join(ROOT, "sim_host", "README.md")])
TOP = ("src/", "include/", "hal/", "sim_host/", "tests/", "docs/", ".ci/")
PATH_RE = re.compile(r"`((?:%s)[A-Za-z0-9_./*-]+)`" % "|".join(re.escape(t) for t in TOP))
LINK_RE = re.compile(r"\]\(([^)\s]+)\)")
FUNC_RE = re.compile(r"`([A-Za-z_][A-Za-z0-9_]*)\(\)`")
# "`name()` in `file`": the page says where the function is.
FUNC_IN_RE = re.compile(r"`([A-Za-z_][A-Za-z0-9_]*)\(\)` in `([A-Za-z0-9_./-]+\.[ch])`")


def slug(heading):
    """GitHub's anchor of a heading."""
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def anchors(path):
    out = set()
    in_code = False
    with open(path) as f:
        for line in f:
            if line.startswith("```"):
                in_code = not in_code
            elif not in_code and line.startswith("#"):
                out.add(slug(line.lstrip("#")))
    return out


def code_files():
    files = subprocess.check_output(["git", "ls-files", "*.c", "*.h"], cwd=ROOT, text=True)
    return [f for f in files.split() if os.path.exists(os.path.join(ROOT, f))]


def definitions():
    """name -> set of files that define it (a function, a macro or a table)."""
    defs = {}
    pat = re.compile(r"^(?:static\s+)?(?:inline\s+)?[A-Za-z_][\w\s\*]*?\b([A-Za-z_]\w*)\s*\(",
                     re.M)
    macro = re.compile(r"^#define\s+([A-Za-z_]\w*)", re.M)
    for f in code_files():
        text = open(os.path.join(ROOT, f), errors="replace").read()
        for m in pat.finditer(text):
            defs.setdefault(m.group(1), set()).add(f)
        for m in macro.finditer(text):
            defs.setdefault(m.group(1), set()).add(f)
    return defs


def check_page(page, defs, problems):
    rel = os.path.relpath(page, ROOT)
    # A template's links are relative to the page it renders (docs/).
    here = os.path.dirname(page)
    if os.path.basename(here) == "templates":
        here = os.path.dirname(here)
    in_code = False
    for n, line in enumerate(open(page), 1):
        if line.startswith("```"):
            in_code = not in_code
            continue
        where = "%s:%d" % (rel, n)
        for target in LINK_RE.findall(line):
            if re.match(r"[a-z]+:", target) or "{{" in target:
                continue  # http:, mailto:, a template's placeholder
            path, _, frag = target.partition("#")
            full = os.path.normpath(os.path.join(here, path)) if path else page
            if not os.path.exists(full):
                problems.append("%s: link to missing %s" % (where, path))
            elif frag and full.endswith(".md") and frag not in anchors(full):
                problems.append("%s: no heading for #%s in %s" % (where, frag,
                                                                   os.path.relpath(full, ROOT)))
        if in_code:
            continue
        for p in PATH_RE.findall(line):
            p = p.rstrip(".")
            if not glob.glob(os.path.join(ROOT, p)) and not p.startswith("docs/figures/src/*"):
                problems.append("%s: names %s, which does not exist" % (where, p))
        for fn in FUNC_RE.findall(line):
            if fn not in defs:
                problems.append("%s: names %s(), defined nowhere" % (where, fn))
        for fn, f in FUNC_IN_RE.findall(line):
            if fn in defs and f not in defs[fn]:
                problems.append("%s: says %s() is in %s; it is in %s" %
                                (where, fn, f, ", ".join(sorted(defs[fn]))))


def main():
    defs = definitions()
    passed = failed = 0
    for page in PAGES:
        problems = []
        check_page(page, defs, problems)
        name = os.path.relpath(page, ROOT)
        if problems:
            failed += 1
            print("FAIL", name)
            for p in problems:
                print("    " + p)
        else:
            passed += 1
            print("PASS", name)
    print("docs: %d passed, %d failed" % (passed, failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
