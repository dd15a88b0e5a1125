"""Regenerate the documentation's measured pages from the jobs' own outputs.

    python -m benchmarks.docs            # copy what results/ holds into docs/generated/
    python -m benchmarks.docs --run      # first run the jobs (minutes), then copy

``--run`` runs ``ballcatch-benchmark --preset compare --out results/compare``, the same
with ``--preset compare-gentle`` into ``results/compare-gentle``, ``python -m
benchmarks.success_map.rules_table`` over both (both catch rules side by side, the
contact-speed CDF), and the speed scripts with ``--markdown`` into ``results/speed/``.
The copy takes ``results.md`` and the maps of the compare run (and the rules table of
the gentle run, where it ran), and the speed scripts' markdown files, into ``docs/generated/``,
which the results and performance pages include (pymdownx.snippets), draws the catches
against compute per step from the compare run's ``summary.json``, copies the maps to
``figures/compare_*.png`` (the README's figure), writes the shipped
agents' records as ``docs/generated/agents.md``, and puts the compare table into the README
between its ``results`` markers. Nothing is typed by hand: each file
names its command and machine.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from .cli_help import plain
from .markdown import table
from .success_map.builtins import package_dir

__all__ = ["COMPARE_FIGURES", "SPEED_SCRIPTS", "agents_markdown", "copy_outputs", "main", "readme_with_table",
           "run_jobs"]

logger = logging.getLogger(__name__)

#: The compare run's files that the results page shows.
COMPARE_FIGURES = ("success_map_linear.png", "success_map_nonlinear.png", "success_gap_linear.png",
                   "success_gap_nonlinear.png")
#: Speed script module -> its arguments for the performance page (``--markdown`` is added).
SPEED_SCRIPTS = {"env_speed": [], "controller_speed": [], "benchmark_speed": ["--repeats", "1"]}
#: The rules table's outputs in the gentle compare run (both rules, the contact-speed CDF).
GENTLE_OUTPUTS = ("results.md", "rules.txt", "contact_speed_cdf.png")
_START, _END = "<!-- results:start -->", "<!-- results:end -->"
_RULES_START, _RULES_END = "<!-- rules:start -->", "<!-- rules:end -->"


def run_jobs(results: Path) -> None:
    """The compare preset into ``results/compare`` and the speed scripts into ``results/speed``.

    Raises
    ------
    subprocess.CalledProcessError
        If a job fails (its own error is on stderr).
    """
    py = sys.executable
    subprocess.run([py, "-m", "benchmarks.success_map", "--preset", "compare", "--out",
                    str(results / "compare")], check=True)
    subprocess.run([py, "-m", "benchmarks.success_map", "--preset", "compare-gentle", "--out",
                    str(results / "compare-gentle")], check=True)
    subprocess.run([py, "-m", "benchmarks.success_map.rules_table", str(results / "compare"),
                    str(results / "compare-gentle")], check=True)
    for module, args in SPEED_SCRIPTS.items():
        subprocess.run([py, "-m", f"benchmarks.speed.{module}", *args, "--markdown",
                        str(results / "speed" / f"{module}.md")], check=True)


def readme_with_table(readme: str, table_md: str, start: str = _START, end: str = _END) -> str:
    """``readme`` with the text between its markers (the results table's by default)
    replaced by ``table_md``.

    Raises
    ------
    ValueError
        If the README lacks the markers.
    """
    pattern = re.compile(re.escape(start) + r".*?" + re.escape(end), re.S)
    if not pattern.search(readme):
        raise ValueError(f"the README has no {start} ... {end} markers")
    return pattern.sub(lambda _: f"{start}\n{table_md.strip()}\n{end}", readme, count=1)


def _rate(record: dict, key: str) -> str:
    return "-" if key not in record else f"{record[key]:.3f}"


def agents_markdown(agents_dir: Path) -> str:
    """The shipped agents' records (``controllers/agents/<name>.json``, written by
    ``python -m benchmarks.training.ship``) as a markdown table: per agent its plant, the
    training command, steps, and success on the seeded benchmark set beside clipped LQR's."""
    rows = []
    for path in sorted(agents_dir.glob("*.json")):
        rec = json.loads(path.read_text())
        n = max(rec["benchmark_ppo"], key=int)
        ppo, lqr = rec["benchmark_ppo"][n], rec["benchmark_lqr_clipped"][n]
        rows.append([f"`{rec['name']}`", rec["dynamics"], f"`{rec['command']}`",
                     f"{rec['checkpoint_step']} of {rec['timesteps']}", n, _rate(ppo, "success_rate"),
                     _rate(ppo, "eq15_success_rate"), _rate(lqr, "success_rate"),
                     _rate(lqr, "eq15_success_rate")])
    header = ["agent", "plant", "training command (last stage)", "checkpoint step", "episodes",
              "success", "within eq. 15", "clipped LQR success", "LQR within eq. 15"]
    note = ("From the agents' records (`controllers/agents/<name>.json`), written by "
            "`python -m benchmarks.training.ship` when each agent was shipped: the success rate on "
            "`env.reset(seed=10_000 + i)`, i < episodes, of the default env of its plant, deterministic "
            "policy. The records name the package versions, not the machine.")
    return note + "\n\n" + table(header, rows) + "\n"


def copy_outputs(results: Path, docs: Path, readme: Path | None = None, figures: Path | None = None,
                 ) -> list[Path]:
    """Copy the jobs' markdown and figures under ``docs/generated``; returns the files written.

    Also writes ``docs/generated/agents.md``, copies the compare maps into ``figures`` (as
    ``compare_<name>``) and the compare table into ``readme``, where those are given.

    Raises
    ------
    FileNotFoundError
        Naming the missing output and the command that makes it.
    """
    compare, speed, out = results / "compare", results / "speed", docs / "generated"
    wanted = [compare / "results.md", *(compare / f for f in COMPARE_FIGURES),
              *(speed / f"{m}.md" for m in SPEED_SCRIPTS)]
    missing = [p for p in wanted if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"missing {', '.join(map(str, missing))}; make them with "
                                "python -m benchmarks.docs --run")
    written = []
    agents = out / "agents.md"
    agents.parent.mkdir(parents=True, exist_ok=True)
    agents.write_text(agents_markdown(package_dir("controllers") / "agents"))
    written.append(agents)
    for src in wanted:
        dst = out / src.parent.name / src.name
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)
        written.append(dst)
    if (compare / "summary.json").is_file():  # catches within eq. 15 against compute per step
        from .figures.catch_compute import FILE_NAME, plot_catch_vs_compute

        dst = out / compare.name / FILE_NAME
        plot_catch_vs_compute(json.loads((compare / "summary.json").read_text()), dst)
        written.append(dst)
    gentle = results / "compare-gentle"
    for name in GENTLE_OUTPUTS:  # both rules side by side, where the gentle compare ran
        if (gentle / name).is_file():
            dst = out / gentle.name / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(gentle / name, dst)
            written.append(dst)
    for name in COMPARE_FIGURES if figures is not None else ():  # the README's figure
        shutil.copyfile(compare / name, figures / f"compare_{name}")
        written.append(figures / f"compare_{name}")
    if readme is not None:
        text = readme_with_table(readme.read_text(), (compare / "results.md").read_text())
        if (gentle / "rules.txt").is_file() and _RULES_START in text:
            rules = "```\n" + (gentle / "rules.txt").read_text().strip() + "\n```"
            text = readme_with_table(text, rules, _RULES_START, _RULES_END)
        readme.write_text(text)
        written.append(readme)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.docs", description=plain(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", action="store_true", help="run the compare preset and the speed scripts first")
    p.add_argument("--results", default="results", help="where the jobs write (default %(default)s)")
    p.add_argument("--docs", default="docs", help="the docs directory (default %(default)s)")
    p.add_argument("--figures", default="figures",
                   help="where the README's figures are ('' for none; default %(default)s)")
    p.add_argument("--readme", default="README.md",
                   help="README whose results table to update ('' for none; default %(default)s)")
    args = p.parse_args(argv)
    results = Path(args.results)
    try:
        if args.run:
            run_jobs(results)
        written = copy_outputs(results, Path(args.docs), Path(args.readme) if args.readme else None,
                               Path(args.figures) if args.figures else None)
    except (FileNotFoundError, ValueError, subprocess.CalledProcessError) as exc:
        print(f"python -m benchmarks.docs: error: {exc}", file=sys.stderr)
        return 1
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
