# SPDX-License-Identifier: GPL-3.0-or-later
"""Write a benchmark's Markdown block into a docs page between markers."""
import pathlib


def write_block(path, name, body):
    """Replace (or append) the block between ``<!-- name -->`` and
    ``<!-- /name -->`` in the Markdown file ``path``."""
    p = pathlib.Path(path)
    text = p.read_text() if p.exists() else "# Benchmarks\n"
    start, end = f"<!-- {name} -->", f"<!-- /{name} -->"
    block = f"{start}\n{body}\n{end}"
    if start in text:
        text = text[:text.index(start)] + block + text[text.index(end) + len(end):]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    p.write_text(text)
