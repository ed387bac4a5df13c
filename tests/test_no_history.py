"""The product speaks of itself: how its work was organised (issue, stop or session numbers,
commit hashes) is told in CHANGELOG.md only, never in the code, the help, the README or docs/."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HISTORY = re.compile(r"\b(issue|stop|session)s? #?[0-9]+|\bthis (issue|session)\b|\bthe issue'?s?\b|"
                     r"\bcommit [0-9a-f]{7}|\(commit\b", re.IGNORECASE)


def shipped_text():
    yield ROOT / "README.md"
    for folder, patterns in (("src", ("*.py", "*.toml", "*.mgp")), ("docs", ("*.md",)), ("benchmarks", ("*.py",)),
                             ("tests", ("*.py",))):
        for pattern in patterns:
            yield from sorted((ROOT / folder).rglob(pattern))


def test_no_development_history_outside_the_changelog():
    found = []
    for path in shipped_text():
        if path == Path(__file__).resolve():
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if HISTORY.search(line):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()[:100]}")
    assert not found, "history belongs in CHANGELOG.md:\n" + "\n".join(found)


def test_the_pattern_catches_what_it_is_for():
    for text in ("until issue 26", "Issue 15 added", "(commit 37da0fd)", "stop 40", "the issue's criterion",
                 "in this session"):
        assert HISTORY.search(text), text
    for text in ("a stop reason", "stopped after 300 generations", "session-scoped", "stops at 0.5"):
        assert not HISTORY.search(text), text
