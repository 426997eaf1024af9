r"""What ``make results`` re-runs after a change to one file: ``results/incremental_plan.csv`` (issue 47).

Starts from a release in which every step of :data:`benchmark.release.STEPS` is done with
today's code (each step's record holds the code its commands run,
:func:`benchmark._release_code.step_code`), then changes the digest of one file, as an edit
would, and asks the release's own :func:`benchmark.release.plan` what it would run. Each step's
time is its measured wall time in the committed ``results/RELEASE.json`` (jdr 0.2.0's full
release, 13.0 h) where it has one, else its estimate; a step that runs in place (``changed``)
is charged, in ``rows_hours``, the method seconds (over its 2 workers) of the rows its benches
recompute: those of each method whose files include the change, from the committed CSVs (the
table commands it runs again take seconds), plus each other command it runs again whole (a
study, a report) at that command's measured time. A dataset step is ``missing`` where this checkout has not its folder and a step
to run reads it (a clone has no ``data/``): counted apart, as it is not the change's doing.
Nothing is run or written but ``--out``.

Usage::

    python -m benchmark.studies.incremental_plan --out results/incremental_plan.csv \
        --change jdr/methods/gharbi2016.py,jdr/methods/jdrnet.py,jdr/methods/zhang2018.py,jdr/maps.py
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _state_all_done(steps) -> dict:
    import jdr
    from benchmark._release_code import step_code
    from benchmark.release import code_id, plan

    state = {"steps": {}}
    order = plan(state={"steps": {}}, version=jdr.__version__, york=ROOT, kodak=ROOT, steps=steps).order
    for step in order:  # needs first, as the release runs them: a step records the code of what it read
        state["steps"][step.name] = {"status": "done", "templates": list(step.commands),
                                     "code": step_code(step.commands),
                                     "needs": {n: code_id(state["steps"].get(n)) for n in step.needs}}
    return state


def plan_after_change(changed: str, *, measured: dict, commands: dict) -> list[dict]:
    """Per step: its status after ``changed`` (a repository path) got another digest, why, and its hours."""
    import jdr
    from benchmark import release
    from jdr.methods import _code

    steps = release.STEPS
    state = _state_all_done(steps)
    real = _code.file_sha
    target = (ROOT / changed).resolve()
    _code.file_sha = lambda path: "0" * 64 if Path(path).resolve() == target else real(path)
    try:
        p = release.plan(state=state, version=jdr.__version__, york=ROOT, kodak=ROOT, steps=steps)
    finally:
        _code.file_sha = real
    rows = []
    label = target.relative_to(ROOT).as_posix()
    for step in p.order:
        seconds = measured.get(step.name) or step.estimate_s
        status = p.status[step.name]
        rows.append(dict(change=changed, step=step.name, status=status, reason=p.reasons.get(step.name, ""),
                         hours=round(seconds / 3600, 3),
                         rows_hours=_in_place_hours(step, label, seconds, commands) if status == "changed" else None))
    return rows


def _in_place_hours(step, label: str, seconds: float, commands: dict) -> float:
    """The hours of a step re-run in place: its benches' changed rows, and whatever else it runs whole.

    A table, a study or a report runs again at that command's measured time (``commands``: command ->
    wall seconds), else at the step's share.
    """
    from benchmark._release_code import is_table

    total = _rows_seconds(step, label)
    for template in step.commands:
        if template.startswith("jdr bench "):
            continue
        command = template.replace("{york}", "../shared/york").replace("{kodak}", "../shared/kodak24")
        if command in commands:
            total += commands[command]
        elif not is_table(template):
            total += seconds / len(step.commands)
    return round(total / 3600, 3)


def _rows_seconds(step, label: str, workers: int = 2) -> float:
    """The method seconds, over ``workers``, of the rows a step re-run in place recomputes after ``label`` changed.

    Read from the step's committed bench CSVs: the rows of each method whose files include ``label``.
    """
    import pandas as pd

    from benchmark._release_code import _owned_by
    from benchmark.release import _is_bench_csv

    total = 0.0
    for name in step.outputs:
        path = ROOT / "results" / name
        if path.suffix != ".csv" or not path.is_file() or not _is_bench_csv(path):
            continue
        table = pd.read_csv(path, usecols=["method", "seconds"])
        for method, seconds in table.groupby("method")["seconds"].sum().items():
            if label in (_owned_by([method]) or [label]):
                total += float(seconds)
    return total / workers


def main(argv=None) -> int:
    """Plan each ``--change``, write ``--out`` and print each change's steps and hours."""
    import json

    import pandas as pd

    from benchmark.studies._study import write_rows

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--change", required=True, help="comma-separated repository paths, one change each")
    parser.add_argument("--state", default=str(ROOT / "results" / "RELEASE.json"),
                        help="the release state whose measured wall times charge each step")
    parser.add_argument("--out", default="results/incremental_plan.csv")
    args = parser.parse_args(argv)
    recorded = json.loads(Path(args.state).read_text())["steps"]
    measured = {name: r.get("wall_s") for name, r in recorded.items() if r.get("status") == "done"}
    commands = {c["command"]: c["wall_s"] for r in recorded.values() for c in r.get("commands", []) if c.get("rc") == 0}
    rows = [row for change in args.change.split(",")
            for row in plan_after_change(change.strip(), measured=measured, commands=commands)]
    table = pd.DataFrame(rows)
    write_rows(args.out, table)
    total = table[table["change"] == table["change"].iloc[0]]["hours"].sum()
    for change, part in table.groupby("change", sort=False):
        runs = part[part["status"].isin(["changed", "stale"])]
        missing = part[part["status"] == "missing"]
        cost = runs["hours"].where(runs["status"] == "stale", runs["rows_hours"]).sum()
        print(f"{change}: {len(runs)} of {len(part)} steps run ({', '.join(runs['step'])}; "
              f"{int((runs['status'] == 'changed').sum())} of them in place), about {cost:.1f} h of {total:.1f} h"
              + (f"; and where this checkout lacks them, {', '.join(missing['step'])} "
                 f"({missing['hours'].sum():.1f} h)" if len(missing) else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
