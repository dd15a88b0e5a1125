"""The documentation's robustness tables, written from the sweeps' own ``robustness.json``.

    python -m benchmarks.success_map.robustness_md OUT [OUT ...] --into docs/generated/robustness

For each sweep output directory ``OUT`` (``ballcatch-benchmark --sweep ... --out OUT``) this
writes ``<field>.md`` into ``--into``: the sweep's command (rebuilt from the plan the sweep
stored), its wall time, workers and the machine, then per plant a table with one row per
controller and one column per level, each cell the catches within eq. 15, the catches at all
in brackets and the share of the same controller's ideal-world catches within eq. 15; and it
copies the sweep's figures as ``<field>_<plant>.png``. No number is typed by hand.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..markdown import table, write_fragment

__all__ = ["main", "robustness_markdown", "sweep_command"]


def _level(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def sweep_command(summary: dict[str, Any]) -> str:
    """The ``ballcatch-benchmark`` command that runs the sweep ``summary`` describes."""
    ideal = summary["ideal"]
    levels = ",".join(_level(v) for v in summary["levels"])
    args = ["--sweep", f"{summary['field']}={levels}", "--grid", ideal["grid"]["spec"],
            "--controllers", ",".join(c["spec"] for c in ideal["controllers"]),
            "--dynamics", ",".join(ideal["dynamics"]), "--seed", str(ideal["seed"]),
            "--episodes-per-cell", str(ideal["episodes_per_cell"]),
            "--workers", str(summary["run"]["workers"])]
    kwargs = ideal.get("env_kwargs") or {}
    if kwargs:
        args += ["--env-kwargs", ",".join(f"{k}={v}" for k, v in kwargs.items())]
    return " ".join(["ballcatch-benchmark", *(shlex.quote(a) for a in args), "--out", "OUT"])


def robustness_markdown(summary: dict[str, Any]) -> str:
    """Per plant, the table of the module docstring from a sweep's ``robustness.json``."""
    field, levels = summary["field"], summary["levels"]
    rows = summary["results"]
    plants = list(dict.fromkeys(r["dynamics"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    parts = []
    for plant in plants:
        body = []
        for c in controllers:
            mine = {_level(r["level"]): r for r in rows if r["dynamics"] == plant and r["controller"] == c}
            if not mine:
                continue
            ideal = next(iter(mine.values()))["ideal_caught_eq15"]
            cells = []
            for level in levels:
                r = mine.get(_level(level))
                if r is None:
                    cells.append("-")
                    continue
                share = "-" if r["share_of_ideal"] is None else f"{100 * r['share_of_ideal']:.0f} %"
                cells.append(f"{r['caught_eq15']} ({r['caught']}), {share}")
            body.append([c, ideal, *cells])
        header = ["controller", "ideal", *(f"{field}={_level(v)}" for v in levels)]
        parts.append(f"{plant} plant, `{field}`: catches within eq. 15 (caught at all), share of the "
                     f"ideal world's within eq. 15\n\n{table(header, body)}")
    return "\n\n".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.success_map.robustness_md",
                                description="write the docs' robustness tables from sweep outputs")
    p.add_argument("outs", nargs="+", type=Path, help="sweep output directories (with robustness.json)")
    p.add_argument("--into", type=Path, required=True, help="directory of the generated pages")
    p.add_argument("--note", default=None, help="a line on how the sweeps ran (e.g. the machine's load)")
    args = p.parse_args(argv)
    for out in args.outs:
        path = out / "robustness.json"
        try:
            summary = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            print(f"robustness_md: cannot read {path}: {exc}", file=sys.stderr)
            return 1
        run = summary["run"]
        note = (f"Wall time {run['wall_time_s']:.0f} s with {run['workers']} worker(s) "
                f"({run['chunks_run']} chunks run, cells already stored reused)."
                + (f" {args.note}" if args.note else ""))
        field = summary["field"]
        write_fragment(args.into / f"{field}.md", sweep_command(summary), robustness_markdown(summary), note)
        for png in sorted(out.glob("robustness_*.png")):
            shutil.copyfile(png, args.into / f"{field}_{png.stem.removeprefix('robustness_')}.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
