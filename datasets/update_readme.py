#!/usr/bin/env python3
"""Rewrites the "## Committed" table of datasets/README.md from the shards' manifest.json files."""
import json
import pathlib

HERE = pathlib.Path(__file__).resolve().parent


def main() -> None:
    rows, totals = [], [0, 0, 0]
    for m in sorted(HERE.glob("*/seeds-*/manifest.json"), key=lambda p: (p.parent.parent.name, int(p.parent.name.split("-")[1]))):
        man = json.loads(m.read_text())
        shard = f"{m.parent.parent.name}/{m.parent.name}/"
        kept = len(man["seeds_kept"])
        rows.append(
            f"| `{shard}` | {man['episodes']} | {kept} | {man['points']} | {man['config_hash']} "
            f"| {man['commit']} | {man['date']} | {man.get('wall_time_s', 0):.0f} |"
        )
        totals[0] += man["episodes"]
        totals[1] += kept
        totals[2] += man["points"]
    table = [
        "| shard | terrains | kept | points | configuration hash | commit | made | wall time (s) |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        f"| **all** | {totals[0]} | {totals[1]} | **{totals[2]}** | | | | |",
    ]
    readme = HERE / "README.md"
    text = readme.read_text()
    head = text.split("## Committed")[0]
    readme.write_text(
        head
        + "## Committed\n\n"
        + "Regenerated from the manifests by `python3 datasets/update_readme.py`.\n\n"
        + "\n".join(table)
        + "\n"
    )
    print(f"{len(rows)} shards, {totals[0]} terrains, {totals[1]} kept, {totals[2]} points")


if __name__ == "__main__":
    main()
