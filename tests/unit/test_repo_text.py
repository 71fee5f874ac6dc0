"""The repository stands alone: no tracked file points outside it.

A paper is cited by its authors and title (never by a section of a reference file kept beside
the repository), a design rule is stated where it applies (never as a path to a design file
outside the repository), and a behaviour is described by what it is (never by the number of
the ticket that asked for it). Checked over every tracked file (``git ls-files``).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: the integrator flips it once the refactor branches have rewritten their files
ENFORCE_TEXT = True

#: (what, pattern); built from pieces so that this file does not match itself
FORBIDDEN: tuple[tuple[str, re.Pattern[str]], ...] = (
    ("a section of the reference file instead of the paper",
     re.compile("REFERENCE" + r" ?§?\d{3}|REFERENCE" + r" §")),
    ("a path outside the repository", re.compile(r"\.\./" + "shared")),
    ("a design or reference file outside the repository",
     re.compile("shared" + r"/(DESIGN|REFERENCE)|\bDESIGN" + r"\.md\b")),
    # issue 7, issues 4 and 5, issue-7, issue7, Issue #3; not a URL path (.../issues/12)
    ("a ticket number instead of what the thing is",
     re.compile(r"(?<![/\w])[Ii]ssues?[ -]?#?\d+\b")),
)


def tracked_files(root: Path) -> list[Path]:
    """Tracked regular text files (git ls-files; every file under root without git)."""
    try:
        out = subprocess.run(["git", "-C", str(root), "ls-files", "-z"], capture_output=True,
                             check=True, timeout=60).stdout.decode()
        paths = [root / p for p in out.split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        paths = [p for p in root.rglob("*") if ".git" not in p.parts]
    return [p for p in paths if p.is_file() and not p.is_symlink()]


def offenders(root: Path, skip: frozenset[str] = frozenset()) -> dict[str, list[str]]:
    """file (relative) -> ['line: what: matched text', ...]."""
    found: dict[str, list[str]] = {}
    for path in tracked_files(root):
        rel = path.relative_to(root).as_posix()
        if rel in skip:
            continue
        data = path.read_bytes()
        if b"\0" in data:
            continue                                  # binary
        for n, line in enumerate(data.decode("utf-8", errors="replace").splitlines(), 1):
            for what, pattern in FORBIDDEN:
                m = pattern.search(line)
                if m:
                    found.setdefault(rel, []).append(f"{n}: {what}: {m.group(0)!r}")
    return found


SELF = Path(__file__).resolve().relative_to(ROOT).as_posix()


def test_repository_stands_alone() -> None:
    found = offenders(ROOT, frozenset({SELF}))
    for rel, hits in sorted(found.items()):
        for h in hits:
            print(f"{rel}:{h}")
    if found and not ENFORCE_TEXT:
        print(f"NOT ENFORCED: {sum(map(len, found.values()))} mentions in {len(found)} files")
        return
    assert not found, f"{len(found)} files point outside the repository: {sorted(found)}"


def test_self_the_check_finds_each_kind(tmp_path: Path) -> None:
    (tmp_path / "a.py").write_text(
        '"""See REFERENCE' + ' §003 and ' + '../shared' + '/x."""\n'
        "# issue 7, issues 4, issue-6, issue7, Issue #3\n"
        "# fine: https://github.com/x/y/issues/12, tissue 5, reissue 2\n")
    (tmp_path / "b.md").write_text("the " + "shared" + "/DESIGN.md rule\n")
    (tmp_path / "c.bin").write_bytes(b"\0issue 7")
    found = offenders(tmp_path)
    assert sorted(found) == ["a.py", "b.md"], found
    assert len(found["a.py"]) == 3 and "'issue 7'" in found["a.py"][2], found
    lines_of_a = {h.split(":")[0] for h in found["a.py"]}
    assert lines_of_a == {"1", "2"}
    assert "'Issue #3'" not in found["a.py"][2]                  # one hit per kind per line
    for text in ("issues 4", "issue-6", "issue7", "Issue #3"):
        assert FORBIDDEN[3][1].search(text), text
    for text in ("/issues/12", "tissue 5", "reissue 2", "an issue with 3 motors"):
        assert not FORBIDDEN[3][1].search(text), text
