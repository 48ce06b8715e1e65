"""Hostile input for the ``moonhop`` command line: every subcommand, every flag, each given the
values of ``HOSTILE`` (plus values of its own kind: ranges, patterns, shards, paths).

The answer is either correct (exit 0, output on stdout) when the value is valid for the flag,
or exactly one line ``error: ...`` on stderr naming the flag, exit code 2; never a panic, and
never a silent success for a value that cannot be valid. Which values are valid is written
down here, flag by flag (``valid``), independently of the code under test.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import pytest

from hostile_common import (
    DEFAULT_DB,
    HOSTILE,
    TINY_TOML,
    TWO_ITEMS_TOML,
    assert_no_crash,
    assert_one_line_error,
    build_tiny,
    run,
)

# Limits of the flags, written out from the documentation (README, `--help`, SPEC).
MAX_TOF_DAYS = 400.0  # scan limit
MAX_VINF_LEVEL_KMS = 5.0  # no database holds a level above it
C_LIGHT_KMS = 299792.458  # a departure's v-infinity stays below it
DAY_S = 86400.0
A_MOON_KM, R_EARTH_KM = 384400.0, 6378.137
MAX_PROPAGATE_DAYS = 2**30 / DAY_S  # the longest propagation: 2^30 s = 12427.57 d
#: The row statuses (SCHEMA.md, the `status` column); `query --status` takes one or `all`.
STATUSES = ("converged", "max_iterations", "singular", "integration_failed", "earth_impact", "out_of_range")


def num(v: str) -> Optional[float]:
    """``v`` as Rust's ``f64::from_str`` reads it (None if it does not parse)."""
    if v.strip() != v or v == "" or "_" in v:
        return None
    try:
        return float(v)
    except ValueError:
        return None


def whole(v: str) -> Optional[int]:
    """``v`` as an unsigned integer, as Rust reads it (an optional '+'; None if it does not parse)."""
    digits = v[1:] if v.startswith("+") else v
    return int(digits) if digits.isdigit() and digits.isascii() else None


def positive(v: str, hi: float = math.inf) -> bool:
    x = num(v)
    return x is not None and math.isfinite(x) and 0 < x <= hi


def speed(v: str) -> bool:
    x = num(v)
    return x is not None and 0 < x < C_LIGHT_KMS


def finite(v: str) -> bool:
    x = num(v)
    return x is not None and math.isfinite(x)


def latitude(v: str) -> bool:
    x = num(v)
    return x is not None and math.isfinite(x) and -90 <= x <= 90


def subscript(v: str) -> bool:
    return v in ("i", "o")


def bound(v: str) -> Tuple[bool, Optional[float]]:
    """A range end: empty (open) or a finite number."""
    if v.strip() == "":
        return True, None
    x = num(v.strip())
    return (x is not None and math.isfinite(x)), x


def theta_range(v: str) -> bool:
    if v.count(":") != 1:
        return False
    (ok_lo, _), (ok_hi, _) = (bound(s) for s in v.split(":"))
    return ok_lo and ok_hi


def tof_range(v: str) -> bool:
    if v.count(":") != 1:
        return False
    (ok_lo, lo), (ok_hi, hi) = (bound(s) for s in v.split(":"))
    if not (ok_lo and ok_hi):
        return False
    lo_, hi_ = (-math.inf if lo is None else lo), (math.inf if hi is None else hi)
    return lo_ <= hi_ and hi_ >= 0 and (lo is None or lo >= 0)


def threads(v: str) -> bool:
    n = whole(v)
    return n is not None and 1 <= n <= 1024


def shard_of(n_items: int) -> Callable[[str], bool]:
    def ok(v: str) -> bool:
        if v.count("/") != 1:
            return False
        k, n = (whole(s.strip()) for s in v.split("/"))
        return k is not None and n is not None and 1 <= k <= n and (k - 1) < n_items
    return ok


def family(v: str) -> bool:
    """A glob (balanced, non-empty classes) or a regex; empty is not a pattern."""
    if v in ("", "re:"):
        return False
    if v.startswith("re:") or any(c in "^$.+()|{}\\" for c in v):
        import re
        try:
            re.compile(v[3:] if v.startswith("re:") else v)
            return True
        except re.error:
            return False
    depth = 0
    for c in v:
        if c == "[":
            depth += 1
        elif c == "]":
            if depth == 0:
                return False
            depth = 0
    return depth == 0 and "[]" not in v and "[!]" not in v


def file_name(v: str) -> bool:
    """An output path that names a file: not empty, not a directory (relative paths are tried
    in an empty directory). A positional argument that starts with '-' is read as a flag (give
    it after `--`)."""
    return v not in ("", ".") and not Path(v).is_dir()


def never(v: str) -> bool:
    return False


def non_negative(v: str) -> bool:
    x = num(v)
    return x is not None and math.isfinite(x) and x >= 0


def at_least_one(v: str) -> bool:
    n = whole(v)
    return n is not None and n >= 1 and n < 2**64


#: Dates given to `phase` and `windows` and whether each names an instant inside DE421
#: (1899-07-29 .. 2053-10-09): ISO 8601 in UTC, a lone day at midnight, a leap second only
#: where IERS inserted one (2016-12-31).
DATES = {"2022-11-16T06:47:44Z": True, "2022-11-08": True, "2030-01-01T12:00:00Z": True, "2016-12-31T23:59:60Z": True,
         "2016-12-30T23:59:60Z": False, "1800-01-01": False, "2100-01-01": False, "2022-13-01": False,
         "2022-11-16T25:00:00Z": False, "2022-02-30": False, "16/11/2022": False}


def date_in_kernel(v: str) -> bool:
    return DATES.get(v, False)


def _matches_a_family(names: List[str]) -> Callable[[str], bool]:
    """A pattern (``family``) that matches a whole family name of the database: globs by fnmatch,
    ``re:`` and regex-looking ones by ``re.fullmatch``."""
    import fnmatch
    import re

    def ok(v: str) -> bool:
        if not family(v):
            return False
        if v.startswith("re:") or any(c in "^$.+()|{}\\" for c in v):
            rx = re.compile(v[3:] if v.startswith("re:") else v)
            return any(rx.fullmatch(n) for n in names)
        return any(fnmatch.fnmatchcase(n, v) for n in names)
    return ok


@dataclass
class Flag:
    """A flag (or positional argument, ``flag=None`` with ``index``) of a subcommand."""

    name: str
    valid: Callable[[str], bool]
    extra: List[str] = field(default_factory=list)
    positional: Optional[int] = None  # index into the base command of a positional argument


RANGE_VALUES = ["nan:10", "10:nan", "inf:", ":inf", "-inf:5", "abc:1", "1:abc", "-5:-1", "400:500",
                "350:10", ":", "0:90", "1:2:3", "10", " 5 : 9 "]
FAMILY_VALUES = ["[", "]", "[BC", "[]", "re:(", "re:", "*", "Bii", "B?io", "[BC]Doo", "re:^B+ii$", "(", "ZZZoo"]
SHARD_VALUES = ["0/2", "3/2", "1/0", "a/b", "1/2/3", "-1/2", "1/1", "1/2", "2/2", "1/", "/2", "18446744073709551616/2"]
THREAD_VALUES = ["1", "2", "1e3", "18446744073709551616", "+1"]
BOOL_FLAGS = {"propagate": ["--json"], "solve": ["--keep-impacts", "--json"], "build": ["--force", "--keep-parts"],
              "info": ["--json"], "query": ["--json"], "validate": ["--json"], "chain": ["--json"], "phase": ["--json"],
              "windows": ["--json"], "flyby": ["--json"], "lowthrust": ["--json"]}
#: Horyu-VI's release elements (a km, e, i, RAAN, argp, nu deg).
HORYU_ELEMENTS = "206076.92,0.9667,28.61,65.96,47.92,148.41"
#: The shipped database's v-infinity levels, km/s.
LEVELS_KMS = [0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.1]
#: `windows`' valid --from dates (its --to is 2030-03-01) and --to dates (its --from is
#: 2030-01-01), of DATES and a few more: in the kernel, and --from before --to.
FROM_OK = {"2022-11-16T06:47:44Z", "2022-11-08", "2030-01-01T12:00:00Z", "2016-12-31T23:59:60Z", "2030-02-01"}
TO_OK = {"2030-01-01T12:00:00Z", "2030-01-15"}


@dataclass
class Sub:
    """A subcommand: a fast valid command line and its flags."""

    base: List[str]
    flags: List[Flag]


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Dict[str, Any]:
    d = tmp_path_factory.mktemp("hostile-cli")
    tiny = build_tiny(d)
    (d / "tiny.toml").write_text(TINY_TOML)
    # The valid values of `build`'s flags each run a build: keep it to a fraction of a second.
    (d / "fast.toml").write_text(TINY_TOML.replace("30.0", "10.0").replace("lat_step_deg = 2.0", "lat_step_deg = 10.0"))
    two = d / "two.toml"
    two.write_text(TWO_ITEMS_TOML)
    s1 = build_tiny(d, "s1.parquet", TWO_ITEMS_TOML, ["--shard", "1/2"])
    s2 = build_tiny(d, "s2.parquet", TWO_ITEMS_TOML, ["--shard", "2/2"])
    junk = d / "junk.parquet"
    junk.write_bytes(b"PAR1 not really")
    (d / "adir").mkdir()
    import moonhop

    names = sorted(set(moonhop.Database.open(DEFAULT_DB).families()["name"].to_list()))
    return {"names": names, "dir": d, "tiny": tiny, "tiny_toml": d / "tiny.toml", "fast_toml": d / "fast.toml", "s1": s1, "s2": s2, "junk": junk}


def subcommands(w: Dict[str, Any]) -> Dict[str, Sub]:
    d = w["dir"]
    paths = [str(w["junk"]), str(d / "adir"), str(d / "missing.parquet"), str(d / "no" / "such" / "dir.parquet")]
    return {
        "propagate": Sub(
            ["propagate", "--vinf-kms", "1.2", "--theta0-deg", "60", "--departure", "o", "--lat-deg", "-18.97",
             "--tof-days", "5"],
            [Flag("--vinf-kms", speed, ["299792.458"]), Flag("--theta0-deg", finite),
             Flag("--departure", subscript, ["i", "o", "I", "io"]),
             Flag("--lat-deg", latitude, ["90", "-90", "90.0001"]),
             Flag("--tof-days", lambda v: positive(v, MAX_PROPAGATE_DAYS),
                  ["1e304", "1e300", "1e7", "12427.567407407407", "12427.5675"]),
             Flag("--rtol", lambda v: positive(v) and 1e-16 <= float(v) < 1, ["1e-10", "1", "1e-16", "1e-300"])]),
        "solve": Sub(
            ["solve", "--vinf-kms", "1.2", "--theta0-deg", "60", "--departure", "o", "--max-tof-days", "10",
             "--lat-step-deg", "5"],
            [Flag("--vinf-kms", speed), Flag("--theta0-deg", finite), Flag("--departure", subscript, ["I"]),
             Flag("--max-tof-days", lambda v: positive(v, MAX_TOF_DAYS), ["400.0001"]),
             Flag("--lat-step-deg", lambda v: positive(v) and 1e-3 <= float(v) <= 10, ["10", "1e-4"]),
             Flag("--max-revs", lambda v: whole(v) is not None and int(v) < 2**32, ["4294967296", "3"]),
             Flag("--impact-alt-km", lambda v: finite(v) and -R_EARTH_KM <= float(v) < A_MOON_KM - R_EARTH_KM,
                  ["-6378.137", "-6379", "378021.863", "378021", "1e6"])]),
        "build": Sub(
            ["build", "--config", str(w["fast_toml"]), "--out", "out.parquet", "--threads", "1"],
            [Flag("--config", never, paths), Flag("--out", file_name, [str(d / "adir"), "."]),
             Flag("--threads", threads, THREAD_VALUES), Flag("--shard", shard_of(1), SHARD_VALUES)]),
        "merge": Sub(
            ["merge", "merged.parquet", str(w["s1"]), str(w["s2"])],
            [Flag("OUT", lambda v: file_name(v) and not v.startswith("-"), [str(d / "adir"), "."], positional=1),
             Flag("SHARD", never, paths, positional=2)]),
        "info": Sub(["info", str(w["tiny"])], [Flag("DB", never, paths, positional=1)]),
        "query": Sub(
            ["query", str(DEFAULT_DB)],
            [Flag("DB", never, paths, positional=1), Flag("--family", family, FAMILY_VALUES),
             Flag("--vinf-kms", lambda v: positive(v, MAX_VINF_LEVEL_KMS), ["0.9", "5", "5.0001"]),
             Flag("--theta0-deg", theta_range, RANGE_VALUES), Flag("--tof-days", tof_range, RANGE_VALUES),
             Flag("--departure", subscript, ["i", "o"]), Flag("--arrival", subscript, ["i", "o"]),
             Flag("--status", lambda v: v in STATUSES or v == "all",
                  [*STATUSES, "all", "any", "ALL", "Converged", "converged ", "earth-impact"])]),
        "validate": Sub(["validate", str(w["tiny"])],
                        [Flag("DB", never, paths, positional=1), Flag("--threads", threads, THREAD_VALUES)]),
        "chain": Sub(
            ["chain", str(DEFAULT_DB), "--theta-deg", "10", "--vinf-kms", "1.2", "--max-legs", "2", "--top", "2"],
            [Flag("DB", never, paths, positional=1), Flag("--theta-deg", finite), Flag("--vinf-kms", positive),
             Flag("--max-legs", at_least_one, ["1", "3"]),
             Flag("--min-legs", lambda v: at_least_one(v) and int(v) <= 2, ["1", "2", "3"]),
             Flag("--top", at_least_one, ["1", "1e3"]), Flag("--beam", at_least_one, ["5", "1e3"]),
             Flag("--objective", lambda v: v in ("max_vinf", "min_vinf", "min_tof", "min_dv"), ["min_dv", "MIN_DV"]),
             # At most --max-alt-km (30,000 km by default).
             Flag("--min-alt-km", lambda v: non_negative(v) and float(v) <= 30_000, ["200", "30000", "30001"]), Flag("--vinf-tol-kms", non_negative, ["0.1"]),
             # At least --min-alt-km (100 here); inf for no bound.
             Flag("--max-alt-km", lambda v: (x := num(v)) is not None and x >= 100, ["200", "50", "100", "30000"]),
             Flag("--max-leg-revs", lambda v: (n := whole(v)) is not None and 0 <= n < 2**64, ["0", "3", "1e3"]),
             # The flights' flags need --date.
             Flag("--max-tried", never, ["3", "40"]), Flag("--oem-dir", never, ["/tmp"]),
             Flag("--capture-alt-km", never, ["100"]),
             Flag("--max-dv-kms", non_negative, ["0.1"]), Flag("--max-total-dv-kms", non_negative, ["0.2"]),
             Flag("--max-tof-days", positive, ["100"]), Flag("--max-leg-tof-days", positive, ["60"]),
             Flag("--families", family, FAMILY_VALUES)]),
        # Horyu-VI's elements released 2 h after the paper's epoch: a flyby 4 d later.
        "flyby": Sub(
            ["flyby", "--epoch", "2017-12-15T16:56:42.2 TDB", "--release-elements", HORYU_ELEMENTS, "--mu", "398600.4418"],
            [Flag("--epoch", never), Flag("--release-elements", never),
             # The other values give no flyby (an impact or a miss): an error of the elements with --mu.
             Flag("--mu", never, ["1e3"]),
             Flag("--max-days", lambda v: (x := num(v)) is not None and 4.2 < x <= 400, ["60", "400", "401"]),
             Flag("--release-state", never, ["1,2,3,4,5,6"]), Flag("--ephemeris", never, paths)]),
        # Horyu-VI's Table 1 from the paper's release (81.5 d, the Sun moved by -30 deg).
        "lowthrust": Sub(
            ["lowthrust", "fly", "--date", "2017-12-15T14:56:42.2 TDB", "--release-elements", HORYU_ELEMENTS, "--mu", "398600.4418",
             "--horyu-table", "1", "--sun-shift-deg", "-30"],
            [Flag("--date", never), Flag("--release-elements", never),
             Flag("--horyu-table", lambda v: v in ("1", "2", "3"), ["1", "2", "3", "1.0"]),
             # Any finite step whose moved Sun stays inside the kernel (a few turns at most).
             Flag("--sun-shift-deg", lambda v: finite(v) and abs(float(v)) <= 3600, ["400", "-30", "1e5"]),
             # The flight (81.539 d of arcs and the coast) at most 1000 d.
             Flag("--coast-after-days", lambda v: non_negative(v) and float(v) <= 1000 - 81.539, ["10", "900", "918.5"]),
             Flag("--spacecraft", lambda v: v in ("lunah-map", "horyu-vi"), ["lunah-map", "horyu-vi", "horyu_vi"]),
             Flag("--arcs", never, paths), Flag("--ephemeris", never, paths)]),
        "phase": Sub(
            ["phase", "2022-11-16T06:47:44Z"],
            [Flag("DATE", date_in_kernel, list(DATES), positional=1), Flag("--ephemeris", never, paths)]),
        "windows": Sub(
            ["windows", str(DEFAULT_DB), "--family", "Bii", "--vinf-kms", "0.9", "--from", "2030-01-01", "--to", "2030-03-01"],
            [Flag("DB", never, paths, positional=1), Flag("--family", _matches_a_family(w["names"]), FAMILY_VALUES),
             Flag("--vinf-kms", lambda v: finite(v) and any(abs(float(v) - x) < 1e-9 for x in LEVELS_KMS),
                  ["0.9", "2.1", "1.0", "0.3"]),
             Flag("--from", lambda v: v in FROM_OK, [*DATES, "2030-02-01", "2030-03-02"]),
             Flag("--to", lambda v: v in TO_OK, [*DATES, "2030-01-15", "2029-12-31", "2030-01-01"]),
             Flag("--ephemeris", never, paths)]),
    }


def cases(w: Dict[str, Any]) -> List[Tuple[str, str, str, List[str], bool]]:
    """(subcommand, flag, value, command line, valid) for every flag and value."""
    out = []
    for sub, spec in subcommands(w).items():
        for f in spec.flags:
            for v in list(HOSTILE.values()) + f.extra:
                if f.positional is not None:
                    args = list(spec.base)
                    args[f.positional] = v
                    if f.name == "SHARD":
                        args = args[:3]  # one shard: the value
                elif f.name in spec.base:
                    args = list(spec.base)
                    args[args.index(f.name) + 1] = v
                else:
                    args = [*spec.base, f.name, v]
                valid = f.valid(v)
                if f.name == "SHARD":
                    valid = False
                out.append((sub, f.name, v, args, valid))
        for b in BOOL_FLAGS.get(sub, []):
            for v in ("nan", "", "x", "1"):
                out.append((sub, b, v, [*spec.base, f"{b}={v}"], False))
        out.append((sub, "--no-such-flag", "1", [*spec.base, "--no-such-flag", "1"], False))
    return out


def check_case(sub: str, flag: str, value: str, args: List[str], valid: bool, cwd: Path) -> None:
    what = f"moonhop {' '.join(repr(a) if a == '' or ' ' in a else a for a in args)}"
    r = run(args, cwd=cwd)
    assert_no_crash(r, what)
    if valid:
        assert r.returncode == 0, f"{what}: a valid value failed: exit {r.returncode}: {r.stderr!r}"
        assert r.stdout.strip(), f"{what}: no output"
        return
    names = [flag]
    if flag.startswith("--") is False:
        names += [value] if value else ["must name a file", "no such file", "empty"]
        if value.startswith("-"):
            # A positional value that starts with '-' is read as a flag (clap names its first
            # letters and tells how to pass it: after `--`).
            names += [f"unexpected argument '{value[:2]}'"]
    line = assert_one_line_error(r, what, names)
    assert "\n" not in line


def test_every_flag_takes_hostile_values(work: Dict[str, Path], tmp_path: Path) -> None:
    """The whole table; failures are collected so that one run lists all of them."""
    all_cases = cases(work)
    assert len(all_cases) > 300
    failures = []
    for sub, flag, value, args, valid in all_cases:
        cwd = tmp_path / f"c{len(failures)}"
        cwd.mkdir(exist_ok=True)
        try:
            check_case(sub, flag, value, args, valid, cwd)
        except AssertionError as e:
            failures.append(str(e).splitlines()[0])
        shutil.rmtree(cwd, ignore_errors=True)
    assert not failures, f"{len(failures)} of {len(all_cases)} cases failed:\n" + "\n".join(failures)


# Regressions: the smallest input of each bug the corpus found.

def test_regress_query_negative_vinf_is_bad_input() -> None:
    r = run(["query", str(DEFAULT_DB), "--vinf-kms", "-1"])
    assert_one_line_error(r, "query --vinf-kms -1", ["--vinf-kms"])


def test_regress_query_theta0_range_is_taken_mod_360() -> None:
    r = run(["query", str(DEFAULT_DB), "--theta0-deg", "400:410", "--vinf-kms", "0.9", "--json"])
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)  # the envelope: fields, then one array per row
    rows = [dict(zip([f["name"] for f in out["fields"]], row)) for row in out["data"]]
    assert rows and all(40 <= row["theta0_deg"] <= 50 for row in rows)


def test_regress_query_negative_tof_range_is_bad_input() -> None:
    assert_one_line_error(run(["query", str(DEFAULT_DB), "--tof-days", "-5:-1"]), "--tof-days -5:-1", ["--tof-days"])
    assert_one_line_error(run(["query", str(DEFAULT_DB), "--tof-days", ":inf"]), "--tof-days :inf", ["--tof-days"])


def test_regress_query_empty_family_is_bad_input() -> None:
    assert_one_line_error(run(["query", str(DEFAULT_DB), "--family", ""]), "--family ''", ["--family"])


def test_regress_usage_errors_are_one_line(work: Dict[str, Path]) -> None:
    # clap's own errors (a value that does not parse, a missing argument) were three lines or more.
    assert_one_line_error(run(["propagate", "--vinf-kms", "abc"]), "--vinf-kms abc", ["--vinf-kms"])
    assert_one_line_error(run(["propagate", "--vinf-kms", "1"]), "missing flags", ["--theta0-deg"])
    # A negative count was read as an unknown flag '-1' (the error did not name --threads).
    assert_one_line_error(run(["validate", str(work["tiny"]), "--threads", "-1"]), "--threads -1", ["--threads"])


def test_regress_tiny_rtol_is_bad_input() -> None:
    # The integrator failed on its first step (exit 1) before.
    base = ["propagate", "--vinf-kms", "1.2", "--theta0-deg", "60", "--departure", "o", "--lat-deg", "0",
            "--tof-days", "5"]
    assert_one_line_error(run([*base, "--rtol", "1e-300"]), "--rtol 1e-300", ["--rtol"])


def test_regress_config_directory_is_bad_input(work: Dict[str, Path], tmp_path: Path) -> None:
    # An I/O error (exit 1) before.
    r = run(["build", "--config", str(work["dir"] / "adir"), "--out", "x.parquet"], cwd=tmp_path)
    assert_one_line_error(r, "--config DIR", ["--config"])


def test_regress_threads_zero_is_bad_input(work: Dict[str, Path]) -> None:
    # Exit code 1 (a failed computation) before.
    assert_one_line_error(run(["validate", str(work["tiny"]), "--threads", "0"]), "--threads 0", ["--threads"])


def test_regress_solve_errors_name_the_flag() -> None:
    base = ["solve", "--vinf-kms", "1.2", "--theta0-deg", "60", "--departure", "o", "--max-tof-days", "10"]
    # Named `lat_step_deg` (the engine's field) before, not the flag.
    assert_one_line_error(run([*base, "--lat-step-deg", "0"]), "--lat-step-deg 0", ["--lat-step-deg"])


def test_regress_solve_impact_altitude_above_the_lunar_orbit_is_bad_input() -> None:
    # Every transfer counted as an Earth impact: an empty table and exit 0.
    base = ["solve", "--vinf-kms", "1.2", "--theta0-deg", "60", "--departure", "o", "--max-tof-days", "10",
            "--lat-step-deg", "5"]
    assert_one_line_error(run([*base, "--impact-alt-km", "1e6"]), "--impact-alt-km 1e6", ["--impact-alt-km"])


def test_regress_build_out_must_name_a_file(work: Dict[str, Path], tmp_path: Path) -> None:
    # `--out ''` computed the whole build, then failed to rename (exit 1).
    r = run(["build", "--config", str(work["tiny_toml"]), "--out", ""], cwd=tmp_path)
    assert_one_line_error(r, "--out ''", ["--out"])
    assert list(tmp_path.iterdir()) == []
