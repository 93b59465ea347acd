"""`jaxgear diagnose` on every CWRU (and MFPT) record in a folder, labels from the file
names, one fixed method (the default chain): per record verdict, margin, band, route,
and a per-category table (end x fault x size x load), as JSON and markdown.

    python benchmarks/diagnose_cwru.py --records ../shared/data/cwru ../shared/data/mfpt \
        --json docs/diagnose_cwru.json --markdown docs/diagnose_cwru.md

Names as the yyxyz/CaseWesternReserveUniversityData mirror spells them:
``<12k|48k>_<Drive|Fan>_End_<IR|OR|B><size>[@pos]_<load>_<record>.mat`` and
``normal_<load>_<record>.mat``; MFPT ``InnerRaceFault_*`` / ``OuterRaceFault_*``. A
fan-end record is read on its FE channel with the SKF 6203, a drive-end one on DE with
the SKF 6205; a record whose file has no speed is estimated tacho-less (1720-1800 rpm).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import re
import sys
import time

FAULTS = {"IR": "inner", "OR": "outer", "B": "ball"}
CWRU_NAME = re.compile(
    r"(?P<rate>12|48)k_(?P<end>Drive|Fan)_End_(?P<kind>IR|OR|B)(?P<size>\d{3})(@(?P<pos>\d+))?"
    r"_(?P<load>\d)_(?P<record>\d+)\.mat$"
)


def label(name: str) -> dict | None:
    m = CWRU_NAME.match(name)
    if m:
        return {
            "dataset": "cwru",
            "end": "DE" if m["end"] == "Drive" else "FE",
            "fault": FAULTS[m["kind"]],
            "position": m["pos"],
            "size_in": int(m["size"]) / 1000,
            "load_hp": int(m["load"]),
            "rate_k": int(m["rate"]),
        }
    m = re.match(r"normal_(\d)_(\d+)\.mat$", name)
    if m:
        return {
            "dataset": "cwru",
            "end": "DE",
            "fault": "none",
            "position": None,
            "size_in": 0.0,
            "load_hp": int(m[1]),
            "rate_k": None,
        }
    m = re.match(r"(Inner|Outer)RaceFault_", name)
    if m:
        return {
            "dataset": "mfpt",
            "end": "-",
            "fault": m[1].lower(),
            "position": None,
            "size_in": None,
            "load_hp": None,
            "rate_k": None,
        }
    return None


def run(paths) -> list[dict]:
    import jaxgear as jg

    rows = []
    for p in paths:
        lab = label(p.name)
        if lab is None:
            continue
        fe = lab["end"] == "FE"
        rec = jg.load_recording(p, channel="FE" if fe else None)
        bearing = "mfpt" if lab["dataset"] == "mfpt" else ("skf6203" if fe else "skf6205")
        t = time.perf_counter()
        d = jg.diagnose(
            rec.signal,
            rec.fs,
            jg.bearing(bearing),
            rec.shaft_hz,
            speed_range=(1720 / 60, 1800 / 60),
        )
        rows.append(
            {
                "file": p.name,
                **lab,
                "bearing": bearing,
                "channel": "FE" if fe else "DE",
                "verdict": d.verdict,
                "correct": d.verdict == lab["fault"],
                "margin_db": d.margin_db,
                "confidence": d.confidence,
                "route": d.route,
                "band_hz": [round(b) for b in d.band_hz],
                "scores": d.scores,
                "speed": d.speed,
                "notes": rec.meta.get("notes", []),
                "wall_s": round(time.perf_counter() - t, 2),
            }
        )
        print(f"{p.name}: {d.verdict} ({d.margin_db:.1f} dB)", file=sys.stderr)
    return rows


def categories(rows) -> dict:
    out = {}
    for r in rows:
        key = (
            f"{r['dataset']} {r['end']} {r['fault']}{'@' + r['position'] if r['position'] else ''}"
        )
        c = out.setdefault(key, {"n": 0, "correct": 0})
        c["n"] += 1
        c["correct"] += int(r["correct"])
    return out


def markdown(rows) -> str:
    lines = [
        "| record | label | verdict | margin | route, band |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lab = f"{r['end']} {r['fault']}" + (f"@{r['position']}" if r["position"] else "")
        lab += f" {r['size_in']:.3f}" if r["size_in"] else ""
        lead = max(r["scores"], key=r["scores"].get)
        verdict = r["verdict"] if r["verdict"] != "none" else f"none (lead {lead})"
        mark = "" if r["correct"] else " ✗"
        lines.append(
            f"| {r['file'].removesuffix('.mat')} | {lab} | {verdict}{mark} | "
            f"{r['margin_db']:.1f} dB | {r['route']}, {r['band_hz'][0] / 1e3:.2g}-"
            f"{r['band_hz'][1] / 1e3:.3g} kHz |"
        )
    lines += ["", "| category | right |", "| --- | --- |"]
    lines += [f"| {k} | {v['correct']}/{v['n']} |" for k, v in sorted(categories(rows).items())]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", nargs="+", required=True, help="folders of .mat records")
    ap.add_argument("--json", help="write the rows and the category table as JSON")
    ap.add_argument("--markdown", help="write the markdown table")
    a = ap.parse_args(argv)
    paths = sorted(p for d in a.records for p in pathlib.Path(d).glob("*.mat"))
    rows = run(paths)
    text = markdown(rows)
    print(text)
    if a.json:
        pathlib.Path(a.json).write_text(
            json.dumps({"rows": rows, "categories": categories(rows)}, indent=1) + "\n"
        )
    if a.markdown:
        pathlib.Path(a.markdown).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
