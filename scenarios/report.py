"""Reports: the table, JSON and JUnit XML of a suite's result."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from drivesim.atomic import atomic_write

from scenarios.baseline import write_json_atomic
from scenarios.runner import SuiteResult, _fmt

COLUMNS = [
    ("scenario", lambda r: r.scenario),
    ("seed", lambda r: str(r.seed)),
    ("result", lambda r: r.verdict),
    ("laps", lambda r: _fmt(r.metrics.get("laps"))),
    ("lap_time", lambda r: _fmt(_round(r.metrics.get("lap_time"), 2))),
    ("coll", lambda r: _fmt(r.metrics.get("collisions"))),
    ("progress", lambda r: _fmt(_round(r.metrics.get("progress"), 1))),
    ("min_clear", lambda r: _fmt(_round(r.metrics.get("min_clearance"), 3))),
    ("return", lambda r: _fmt(_round(r.metrics.get("return"), 1))),
    ("steps", lambda r: _fmt(r.metrics.get("steps"))),
    ("hash", lambda r: r.trajectory_hash[:8]),
    ("wall_s", lambda r: f"{r.wall_time:.1f}"),
]


def _round(v, n):
    return None if v is None else round(float(v), n)


def format_table(result: SuiteResult) -> str:
    rows = [[name for name, _ in COLUMNS]] + [[f(r) for _, f in COLUMNS] for r in result.runs]
    widths = [max(len(row[i]) for row in rows) for i in range(len(COLUMNS))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    counts = {}
    for r in result.runs:
        counts[r.verdict] = counts.get(r.verdict, 0) + 1
    summary = ", ".join(f"{n} {v.lower()}" for v, n in sorted(counts.items()))
    lines.append("")
    lines.append(f"suite {result.suite!r}, driver {result.driver!r}: {len(result.runs)} runs ({summary}) "
                 f"in {result.wall_time:.1f} s on {result.workers} worker(s)")
    skipped = [r for r in result.runs if r.status == "n/a"]
    if skipped:
        why = sorted({r.notes[0] for r in skipped if r.notes})
        lines.append(f"not applicable ({len(skipped)} run(s) skipped, the driver cannot drive them): "
                     + ", ".join(sorted({r.scenario for r in skipped})) + (f" ({'; '.join(why[:2])})" if why else ""))
    for note in result.notes:
        lines.append(f"note: {note}")
    if result.failures:
        lines.append(f"FAILED: {len(result.failures)} run(s)")
        for r in result.failures:
            lines.append(f"  {r.key} [{r.verdict}]: " + "; ".join(r.reasons()))
        hash_only = [r for r in result.failures if r.hash_only]
        if hash_only:
            lines.append(f"{len(hash_only)} of them changed trajectory only, every metric within tolerance: if the "
                         "change of the simulator or policy is deliberate, re-record with --update-baseline")
    else:
        lines.append("PASSED")
    return "\n".join(lines)


def write_json(path: str | Path, result: SuiteResult) -> None:
    write_json_atomic(path, result.to_dict())


def junit_xml(result: SuiteResult) -> str:
    suite = ET.Element(
        "testsuite", name=result.suite, tests=str(len(result.runs)),
        failures=str(sum(r.failed and r.status != "error" for r in result.runs)),
        errors=str(sum(r.status == "error" for r in result.runs)),
        skipped=str(sum(r.status in ("xfail", "n/a") for r in result.runs)),
        time=f"{result.wall_time:.3f}",
    )
    props = ET.SubElement(suite, "properties")
    ET.SubElement(props, "property", name="driver", value=result.driver)
    for r in result.runs:
        case = ET.SubElement(suite, "testcase", classname=f"scenarios.{result.suite}.{r.scenario}",
                             name=f"seed={r.seed}", time=f"{r.wall_time:.3f}")
        if r.status == "error":
            el = ET.SubElement(case, "error", message=r.reasons()[0] if r.reasons() else "error")
            el.text = r.error
        elif r.failed:
            el = ET.SubElement(case, "failure", message="; ".join(r.reasons()), type=r.verdict)
            el.text = "\n".join(r.reasons())
        elif r.status == "xfail":
            ET.SubElement(case, "skipped", message="expected failure: " + "; ".join(r.criteria_failures))
        elif r.status == "n/a":
            ET.SubElement(case, "skipped", message="not applicable: " + "; ".join(r.notes))
        out = ET.SubElement(case, "system-out")
        out.text = " ".join(f"{k}={_fmt(v)}" for k, v in r.metrics.items() if k != "lap_times") + \
            f" hash={r.trajectory_hash}"
    ET.indent(suite)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(suite, encoding="unicode") + "\n"


def write_junit(path: str | Path, result: SuiteResult) -> None:
    with atomic_write(path) as fh:
        fh.write(junit_xml(result))
