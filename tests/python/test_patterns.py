"""One family-pattern language: the same patterns give the same rows through ``moonhop query
--family`` (CLI, JSON) and ``Database.query(name=...)`` (Python), and the rows an independent
reading of the documented language expects (Python's ``fnmatch`` for globs, ``re.fullmatch``
for regexes: whole names, a list selecting what any of its patterns selects)."""

from __future__ import annotations

import fnmatch
import json
import re
from typing import Any, List, Sequence, Set, Tuple, Union

import pytest

import moonhop
from moonhop import InvalidInputError

from hostile_common import DEFAULT_DB, run

Pattern = Union[str, List[str]]
#: Filters that keep the CLI's JSON small; the same ones are given to Python.
VINF_KMS = 0.9

PATTERNS: List[Pattern] = [
    "Bii", "Doo", "*oo", "B?oo", "[BC]Doo", "[!BC]*i", "[A-C]*io",
    "re:Do",            # whole name: no family is called "Do" (the CLI used to search anywhere)
    "re:.*Do.*", "re:B+ii", "re:^C+o.$", "D(o|i)o", "^B.*oo$",
    ["Bii", "D*"], ["re:C+oo", "*io", "Bii"], ["Bii", "Bii"], "ZZZoo",
]
BAD: List[Pattern] = ["", "re:", "[BC", "[]", "]x", "(", "re:(", ["Bii", ""], []]


def expected_names(names: Set[str], pattern: Pattern) -> Set[str]:
    """The documented language, read independently of its implementation."""
    pats = [pattern] if isinstance(pattern, str) else pattern

    def one(p: str, n: str) -> bool:
        if p.startswith("re:"):
            return re.fullmatch(p[3:], n) is not None
        if any(c in "^$.+()|{}\\" for c in p):
            return re.fullmatch(p, n) is not None
        return fnmatch.fnmatchcase(n, p)

    return {n for n in names if any(one(p, n) for p in pats)}


def cli_rows(pattern: Pattern) -> Set[Tuple[str, int, int]]:
    pats = [pattern] if isinstance(pattern, str) else pattern
    flags = [x for p in pats for x in ("--family", p)]
    r = run(["query", str(DEFAULT_DB), "--json", "--vinf-kms", str(VINF_KMS), *flags])
    assert r.returncode == 0, r.stderr
    out: Any = json.loads(r.stdout)
    if isinstance(out, dict):  # the envelope: fields, then data rows
        cols = [f["name"] for f in out["fields"]]
        recs = [dict(zip(cols, row)) for row in out["data"]]
        assert out["count"] == len(recs)
    else:
        recs = out
    return {(x["name"], x["branch_id"], x["branch_seq"]) for x in recs}


def python_rows(db: moonhop.Database, pattern: Pattern) -> Set[Tuple[str, int, int]]:
    # Both sides at their default status (converged rows, moonhop_db::query::DEFAULT_STATUS).
    df = db.query(name=pattern, vinf_kms=VINF_KMS)
    return set(zip(df["name"].to_list(), df["branch_id"].to_list(), df["branch_seq"].to_list()))


@pytest.fixture(scope="module")
def db() -> moonhop.Database:
    return moonhop.Database.open(DEFAULT_DB)


@pytest.mark.parametrize("pattern", PATTERNS, ids=str)
def test_cli_and_python_select_the_same_rows(db: moonhop.Database, pattern: Pattern) -> None:
    names = set(db.transfers["name"].unique().to_list())
    want = expected_names(names, pattern)
    got_py = python_rows(db, pattern)
    assert got_py == cli_rows(pattern)
    assert {n for n, _, _ in got_py} == want & set(db.query(vinf_kms=VINF_KMS)["name"].to_list())
    assert db.family_names(pattern) == sorted(want)


def test_the_examples_select_what_they_say(db: moonhop.Database) -> None:
    names = db.family_names("*")
    assert db.family_names("re:Do") == [] and "Doo" in names
    assert db.family_names("re:.*Do.*") == sorted(n for n in names if "Do" in n)
    assert db.family_names("Doo") == ["Doo"]


@pytest.mark.parametrize("pattern", BAD, ids=str)
def test_bad_patterns_are_refused_by_both(db: moonhop.Database, pattern: Sequence[str]) -> None:
    with pytest.raises(InvalidInputError):
        db.query(name=pattern)
    pats = [pattern] if isinstance(pattern, str) else list(pattern)
    if not pats:
        return  # the CLI has no empty list: no --family flag means every family
    r = run(["query", str(DEFAULT_DB), "--json", *[x for p in pats for x in ("--family", p)]])
    assert r.returncode == 2 and "--family" in r.stderr, r.stderr
