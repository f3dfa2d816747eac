#!/usr/bin/env python3
"""Checks the relative links of the project's Markdown: every `](path)`, `](path#anchor)` and
`](#anchor)` in README.md, DEVELOPERS.md and docs/*.md must name a file or folder that exists
and, for an anchor into a Markdown file, a heading of that file (GitHub's slugs: lower case,
punctuation dropped, spaces to hyphens, a repeated heading numbered -1, -2, ...).

Usage: scripts/check-doc-links.py [FILE.md ...]   (default: the files above). Exit 1 on a
broken link, listing each with its file and line.
"""

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINK = re.compile(r"\]\(([^)\s]+)\)")
FENCE = re.compile(r"^\s*(```|~~~)")


def slug(heading: str) -> str:
    text = re.sub(r"[`*_]", "", heading.strip()).lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set:
    seen = {}
    out = set()
    in_fence = False
    for line in path.read_text(encoding="utf-8").splitlines():
        if FENCE.match(line):
            in_fence = not in_fence
            continue
        m = None if in_fence else re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            base = slug(m.group(1))
            n = seen.get(base, 0)
            seen[base] = n + 1
            out.add(base if n == 0 else f"{base}-{n}")
    return out


def check(md: Path) -> list:
    errors = []
    in_fence = False
    for number, line in enumerate(md.read_text(encoding="utf-8").splitlines(), 1):
        if FENCE.match(line):
            in_fence = not in_fence
            continue
        if in_fence:
            continue
        for target in LINK.findall(line):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:
                continue
            path_part, _, anchor = target.partition("#")
            dest = (md.parent / path_part).resolve() if path_part else md
            where = f"{md.relative_to(ROOT)}:{number}: ]({target})"
            if not dest.exists():
                errors.append(f"{where}: {path_part} does not exist")
            elif anchor:
                if dest.suffix != ".md" or dest.is_dir():
                    errors.append(f"{where}: an anchor into a file that is not Markdown")
                elif anchor not in anchors(dest):
                    errors.append(f"{where}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    return errors


def main() -> int:
    files = [Path(a).resolve() for a in sys.argv[1:]] or [
        ROOT / "README.md",
        ROOT / "DEVELOPERS.md",
        *sorted((ROOT / "docs").glob("*.md")),
    ]
    errors = []
    links = 0
    for md in files:
        if not md.exists():
            errors.append(f"{md}: missing")
            continue
        links += sum(len(LINK.findall(l)) for l in md.read_text(encoding="utf-8").splitlines())
        errors.extend(check(md))
    for e in errors:
        print(e)
    print(f"check-doc-links: {len(files)} files, {links} links, {len(errors)} broken")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
