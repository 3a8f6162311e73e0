"""Summarise a log of property runs (FERLCTL_PROPERTIES_LOG) into failure classes, as FAILURES.md lists them.

python -m tests.properties.survey build/properties.log [--title TEXT]
"""

from __future__ import annotations

import argparse
import json
import re
from collections import Counter, defaultdict
from pathlib import Path


def violation_class(violation: str) -> str:
    """A violation without its particulars: the exception type, not its message."""
    if violation.startswith("traceback:"):
        match = re.match(r"traceback: ([\w.]+)", violation)
        return f"traceback ({match.group(1) if match else '?'})"
    if violation.endswith("holds non-finite values"):
        return "exit 0 with non-finite values in the output"
    return re.sub(r"\(.*\)|\[.*\]|: .*", "", violation).strip()


def mutation_class(what: str) -> str:
    """A mutation without its particulars: which part of which file, and what kind of change."""
    what = re.sub(r"rows \[[\d, ]+\]", "rows", what)
    return re.sub(r"\.\d+\b", ".N", what)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path)
    parser.add_argument("--examples", type=int, default=3, help="Example mutations shown per class.")
    args = parser.parse_args()
    records = [json.loads(line) for line in args.log.read_text().splitlines() if line.strip()]
    failing = [r for r in records if r["violations"]]
    print(f"{len(records)} runs, {len(failing)} break the promise\n")
    totals = Counter(violation_class(v) for r in failing for v in r["violations"])
    for name, count in totals.most_common():
        print(f"- {name}: {count}")
    classes: dict[tuple[str, str], list[dict[str, object]]] = defaultdict(list)
    for record in failing:
        for violation in record["violations"]:
            classes[(violation_class(violation), record["test"])].append(record)
    print("\n| violation | reader (command <- artefact) | runs | example mutations -> what happened |")
    print("| --- | --- | --- | --- |")
    for (violation, test), group in sorted(classes.items(), key=lambda item: (-len(item[1]), item[0])):
        seen: dict[str, str] = {}
        for record in group:
            key = mutation_class(str(record["mutation"]))
            message = record["message"] if record["code"] not in (0, 3) else f"exit {record['code']}"
            seen.setdefault(key, str(message).replace("|", "/")[:140])
        shown = "; ".join(f"`{m}` -> {msg}" for m, msg in list(seen.items())[: args.examples])
        print(f"| {violation} | {test} | {len(group)} | {shown} |")


if __name__ == "__main__":
    main()
