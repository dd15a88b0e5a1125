"""Both catch rules side by side: the paper's (any contact speed) and the gentle one (a cap).

Two success-map runs of the same grid and controllers, one per rule (``--preset compare`` and
``--preset compare-gentle``, which adds ``catch_speed_max=2.0``), are read back from their
output directories (``episodes.csv``, ``ceiling.csv``) and joined per plant and controller:

- *caught*: cells with a catch in an episode that kept eq. 15 (as ``in eq.15``);
- *ceiling*: cells the ``eq15`` ceiling calls catchable. Exact on the linear plant. On the
  nonlinear plant it is an outer relaxation, so the plant's ceiling is a bracket: the cells
  some controller of the run caught within eq. 15 (a lower bound, achieved) and the
  relaxation's catchable cells (the certified upper bound); its width is their difference;
- *v_med*: the median contact speed of the catches (m/s).

``python -m benchmarks.success_map.rules_table PAPER_DIR GENTLE_DIR`` prints the table and
writes ``contact_speed_cdf.png`` (contact-speed CDF per controller, both plants, both rules)
into GENTLE_DIR, or where ``--figure`` says. The two runs must be one comparison
(:func:`check_pair`): the same grid, seed, episodes per cell, plants and env config but for
the catch rule, at least one controller in common, PAPER_DIR without a contact-speed cap and
GENTLE_DIR with one; else it says which field differs and exits 2. A controller that ran
under one rule only shows ``-`` under the other.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RULE_LABELS", "check_pair", "contact_speed_cdf", "format_rules", "main", "read_run",
           "rule_summary"]

#: Display names of the two rules, in table order.
RULE_LABELS = ("paper", "gentle")
Rows = list[dict[str, Any]]


def read_run(out: Path) -> tuple[Rows, Rows]:
    """Episode rows and ceiling rows of one success-map output directory (numbers parsed)."""
    out = Path(out)
    for name in ("episodes.csv", "ceiling.csv"):
        if not (out / name).is_file():
            raise FileNotFoundError(f"{out / name} missing: run the success map with --ceiling into {out}")
    with open(out / "episodes.csv", newline="") as fh:
        episodes = [{**r, "cell": int(r["cell"]), "success": int(r["success"]),
                     "constraint_violations": int(r["constraint_violations"]),
                     "catch_speed": float(r["catch_speed"])} for r in csv.DictReader(fh)]
    with open(out / "ceiling.csv", newline="") as fh:
        ceiling = [{**r, "cell": int(r["cell"]), "catchable": int(r["catchable"])}
                   for r in csv.DictReader(fh)]
    return episodes, ceiling


def _summary(out: Path) -> dict[str, Any]:
    path = Path(out) / "summary.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} missing: give the output directory of a success-map run")
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path} cannot be read: {exc}") from None


def check_pair(paper_dir: Path, gentle_dir: Path) -> None:
    """Refuse two runs that are not one comparison of the two catch rules.

    Raises
    ------
    ValueError
        If the runs' ``summary.json`` differ in grid, seed, episodes per cell, plants or an
        env config field other than ``catch_speed_max``, share no controller, or if PAPER_DIR
        has a contact-speed cap or GENTLE_DIR has none (the directories swapped).
    FileNotFoundError
        If a run has no ``summary.json``.
    """
    paper, gentle = _summary(paper_dir), _summary(gentle_dir)
    same = {"grid": lambda s: s.get("grid", {}).get("spec"), "seed": lambda s: s.get("seed"),
            "episodes_per_cell": lambda s: s.get("episodes_per_cell"),
            "dynamics": lambda s: s.get("dynamics")}
    for name, get in same.items():
        if get(paper) != get(gentle):
            raise ValueError(f"the two runs differ in {name}: {get(paper)!r} in {paper_dir}, "
                             f"{get(gentle)!r} in {gentle_dir}")
    labels = [[c.get("label") for c in s.get("controllers", [])] for s in (paper, gentle)]
    if not set(labels[0]) & set(labels[1]):
        raise ValueError(f"the two runs have no controller in common: {labels[0]!r} in {paper_dir}, "
                         f"{labels[1]!r} in {gentle_dir}")
    for d, config in paper.get("env_config", {}).items():
        other = gentle.get("env_config", {}).get(d, {})
        for key in sorted(set(config) | set(other)):
            if key != "catch_speed_max" and config.get(key) != other.get(key):
                raise ValueError(f"the two runs differ in the {d} env's {key}: {config.get(key)!r} in "
                                 f"{paper_dir}, {other.get(key)!r} in {gentle_dir}")
        if config.get("catch_speed_max") is not None or other.get("catch_speed_max") is None:
            raise ValueError("PAPER_DIR must be a run without a contact-speed cap, GENTLE_DIR one with it; "
                             f"catch_speed_max is {config.get('catch_speed_max')!r} in {paper_dir} and "
                             f"{other.get('catch_speed_max')!r} in {gentle_dir}")


def _clean_cells(rows: Rows) -> set[int]:
    return {r["cell"] for r in rows if r["success"] and r["constraint_violations"] == 0}


def rule_summary(episodes: Rows, ceiling: Rows) -> list[dict[str, Any]]:
    """Per plant: the ceiling (bracket on the nonlinear plant) and per controller its catches.

    Returns one record per plant: ``dynamics``, ``bound`` (``"exact"``/``"upper"``), ``upper``
    (the eq15 ceiling's catchable cells), ``lower`` (cells any controller caught within
    eq. 15 and the ceiling allows), ``width`` (upper - lower) and ``controllers``: a list of
    ``{controller, caught, share, median_speed, catches}`` with ``share`` = caught / upper.
    """
    out = []
    for d in dict.fromkeys(r["dynamics"] for r in episodes):
        ceil = [r for r in ceiling if r["dynamics"] == d and r["rules"] == "eq15"]
        catchable = {r["cell"] for r in ceil if r["catchable"]}
        rows = [r for r in episodes if r["dynamics"] == d]
        per = []
        for c in dict.fromkeys(r["controller"] for r in rows):
            mine = [r for r in rows if r["controller"] == c]
            speeds = [r["catch_speed"] for r in mine if r["success"]]
            caught = len(_clean_cells(mine))
            per.append({"controller": c, "caught": caught,
                        "share": caught / len(catchable) if catchable else None,
                        "median_speed": float(np.median(speeds)) if speeds else None,
                        "catches": speeds})
        lower = len(_clean_cells(rows) & catchable)
        bound = ceil[0]["bound"] if ceil else "exact"
        out.append({"dynamics": d, "bound": bound, "upper": len(catchable), "lower": lower,
                    "width": len(catchable) - lower, "controllers": per})
    return out


def _ceiling_text(p: dict[str, Any]) -> str:
    if p["bound"] == "exact":
        return f"{p['upper']} (exact)"
    return f"[{p['lower']}, {p['upper']}] (width {p['width']})"


def format_rules(summaries: dict[str, list[dict[str, Any]]]) -> str:
    """Text table: per plant and controller, caught/ceiling and median contact speed per rule."""
    rules = [r for r in RULE_LABELS if r in summaries] + [r for r in summaries if r not in RULE_LABELS]
    head = ["plant", "controller"] + [h for r in rules for h in (f"{r}: caught/ceiling", f"{r}: v_med")]
    lines = []
    plants = dict.fromkeys(p["dynamics"] for r in rules for p in summaries[r])
    for d in plants:
        by_rule = {r: next((p for p in summaries[r] if p["dynamics"] == d), None) for r in rules}
        lines.append([d, "ceiling"] + [x for r in rules for x in
                                       ((_ceiling_text(by_rule[r]), "") if by_rule[r] else ("-", ""))])
        names = dict.fromkeys(c["controller"] for p in by_rule.values() if p for c in p["controllers"])
        for name in names:
            cells = []
            for r in rules:
                c = next((c for c in by_rule[r]["controllers"] if c["controller"] == name), None) \
                    if by_rule[r] else None
                if c is None:
                    cells += ["-", "-"]
                    continue
                share = "" if c["share"] is None else f" ({100 * c['share']:.1f}%)"
                cells += [f"{c['caught']}/{by_rule[r]['upper']}{share}",
                          "-" if c["median_speed"] is None else f"{c['median_speed']:.2f}"]
            lines.append([d, name] + cells)
    widths = [max(len(h), *(len(x[i]) for x in lines)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" if i < 2 else f"{{:>{w}}}" for i, w in enumerate(widths))
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths))]
                     + [fmt.format(*x) for x in lines])


def contact_speed_cdf(summaries: dict[str, list[dict[str, Any]]], path: Path) -> Path:
    """Contact-speed CDF of the catches per controller: one panel per plant, one line style per rule."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plants = list(dict.fromkeys(p["dynamics"] for s in summaries.values() for p in s))
    fig, axes = plt.subplots(1, len(plants), figsize=(6 * len(plants), 4.5), squeeze=False)
    styles = {"paper": "-", "gentle": "--"}
    colours: dict[str, Any] = {}
    for ax, d in zip(axes[0], plants):
        for rule, summary in summaries.items():
            plant = next((p for p in summary if p["dynamics"] == d), None)
            for c in plant["controllers"] if plant else []:
                speeds = np.sort(np.asarray(c["catches"], dtype=float))
                if not len(speeds):
                    continue
                colour = colours.setdefault(c["controller"], f"C{len(colours)}")
                ax.step(np.r_[0.0, speeds], np.arange(len(speeds) + 1) / len(speeds), where="post",
                        color=colour, linestyle=styles.get(rule, ":"),
                        label=f"{c['controller']} ({rule}, {len(speeds)} catches)")
        ax.axvline(2.0, color="grey", linewidth=0.8)
        ax.set(title=f"{d} plant", xlabel="contact speed (m/s)", ylabel="fraction of catches",
               xlim=(0, None), ylim=(0, 1.02))
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.success_map.rules_table",
                                description="The paper rule and the gentle rule side by side.")
    p.add_argument("paper_dir", type=Path, help="output of --preset compare")
    p.add_argument("gentle_dir", type=Path, help="output of --preset compare-gentle")
    p.add_argument("--figure", type=Path, default=None, help="CDF figure path (default GENTLE_DIR/...)")
    args = p.parse_args(argv)
    try:
        check_pair(args.paper_dir, args.gentle_dir)
        summaries = {label: rule_summary(*read_run(d)) for label, d in zip(RULE_LABELS, (args.paper_dir,
                                                                                          args.gentle_dir))}
    except (FileNotFoundError, ValueError) as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    table = format_rules(summaries)
    (args.gentle_dir / "rules.txt").write_text(table + "\n")
    figure = contact_speed_cdf(summaries, args.figure or args.gentle_dir / "contact_speed_cdf.png")
    print(table)
    print(f"outputs: {args.gentle_dir / 'rules.txt'}, {figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
