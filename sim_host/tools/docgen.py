"""Markdown documents from templates: the one mechanism behind every
generated page in docs/ (paper-reproduction.md, speed-loop.md,
can-protocol.md).

A template (docs/templates/NAME.md) is the page's prose, written as Markdown.
`{{name}}` stands for a value the page's generator computes: a number, a
sentence, a whole table. Names are letters, digits, '_' and '.'. Rules:

  - every placeholder must get a value, or rendering fails (so a renamed
    value or a typo cannot leave a hole in a page);
  - a placeholder alone on its line whose value is empty removes that line
    and the blank line after it (an optional paragraph);
  - a rendered page starts with one comment line naming its template and the
    command that regenerates it; a fragment (a template included in other
    pages through a placeholder) has no such line.

Values can travel between generators as a JSON file (save_values /
load_values): an entry is a string, or {"template": NAME, "values": {...}},
which load_values renders as a fragment. The speed-loop report hands its
comparison to the paper reproduction that way.

A generator calls page() (or fragment()) and write(); its check mode (for
`make test`) compares with differences().
"""
import difflib
import json
import os
import re

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
TEMPLATES = os.path.join(ROOT, "docs", "templates")

NAME = r"[A-Za-z_][A-Za-z0-9_.]*"
PLACEHOLDER = re.compile(r"\{\{(%s)\}\}" % NAME)
# one pass: a placeholder alone on its line (with the blank line after it), or inline
TOKEN = re.compile(r"^\{\{(?P<alone>%s)\}\}\n(?P<blank>\n)?|\{\{(?P<inline>%s)\}\}"
                   % (NAME, NAME), re.M)


class TemplateError(Exception):
    pass


def template_path(name):
    """docs/templates/NAME (".md" added when missing)."""
    return os.path.join(TEMPLATES, name if name.endswith(".md") else name + ".md")


def fill(text, values, where="template"):
    """The text with every {{name}} replaced by str(values[name])."""
    missing = sorted({m.group(1) for m in PLACEHOLDER.finditer(text)} - set(values))
    if missing:
        raise TemplateError("%s: no value for %s" % (where, ", ".join(missing)))

    def one(m):
        if m.group("inline") is not None:
            return str(values[m.group("inline")])
        v = str(values[m.group("alone")]).rstrip("\n")
        return "" if v == "" else v + "\n" + (m.group("blank") or "")
    return TOKEN.sub(one, text)


def read_template(name):
    with open(template_path(name)) as f:
        return f.read()


def fragment(name, values):
    """A fragment template filled in, without the header line and without
    trailing newlines (it is placed where its placeholder stands)."""
    return fill(read_template(name), values, "docs/templates/" + os.path.basename(
        template_path(name))).rstrip("\n")


def header(name, command):
    rel = os.path.relpath(template_path(name), ROOT)
    return ("<!-- Generated from %s by `%s`: edit the template, not this file. -->\n"
            % (rel, command))


def page(name, values, command):
    """A whole page: the header line, then the template filled in."""
    rel = os.path.relpath(template_path(name), ROOT)
    return header(name, command) + fill(read_template(name), values, rel)


def write(path, text):
    with open(path, "w") as f:
        f.write(text)
    print(path)


def differences(path, text, limit=40):
    """'' when the file holds exactly text, else the start of a unified diff."""
    try:
        with open(path) as f:
            have = f.read()
    except OSError as e:
        return str(e)
    if have == text:
        return ""
    diff = difflib.unified_diff(have.splitlines(), text.splitlines(), path, "generated",
                                lineterm="", n=1)
    lines = list(diff)
    return "\n".join(lines[:limit] + (["..."] if len(lines) > limit else []))


def save_values(path, values):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as f:
        json.dump(values, f, indent=1, sort_keys=True)
        f.write("\n")


def load_values(path):
    """name -> string; fragment entries are rendered."""
    with open(path) as f:
        raw = json.load(f)
    out = {}
    for k, v in raw.items():
        if isinstance(v, dict):
            out[k] = fragment(v["template"], v["values"])
        else:
            out[k] = str(v)
    return out
