"""`jaxgear.diagnose` on every CWRU (and MFPT) record in one or more folders, labels
parsed from the file names, one fixed method (the default chain): per record the
verdict, its confidence and margin, route and band, speed source, and a per-category
table (dataset x end x fault@position x size x load) and a per-family one (right, wrong
family, none: the issue's targets), as JSON and markdown. ``null p`` is the verdict's
significance against off-kinematic combs (`jaxgear.Diagnosis.significance`).

    python benchmarks/diagnose_cwru.py --records ../shared/data \\
        --json docs/diagnose_cwru.json --markdown docs/diagnose_cwru.md

Folders are searched recursively. ``--routes raw,drs,cpw`` runs another chain of
`jaxgear.diagnostics.ALL_ROUTES` (e.g. with the discrete/random separation) for comparison.
``--pieces N`` diagnoses each record cut into N disjoint pieces of equal length instead
(a held-out-like check: a rule that holds on a whole record should hold on most of its
pieces); each piece is a row, and the table counts pieces. ``--confirm`` runs the chain
with `jaxgear.diagnose`'s ``confirm`` option (a raw band's verdict must also lead in the
record's random part).

Names as the CWRU archive mirrors spell them (e.g. yyxyz/CaseWesternReserveUniversityData):
``<12k|48k>_<Drive|Fan>_End_<IR|OR|B><size>[@pos]_<load>_<record>.mat`` and
``normal_<load>_<record>.mat``; MFPT ``InnerRaceFault_*`` / ``OuterRaceFault_*`` and the
healthy ``baseline_<n>.mat``. A
fan-end record is read on its FE channel with the SKF 6203, a drive-end one on DE with the
SKF 6205; a file with no speed gets the tacho-less estimate over the motor's range
(`jaxgear.diagnostics.CWRU_SPEED_RANGE_RPM`). CWRU's own download names (``105.mat``) and
names with no record number whose variables give it (``B007_0.mat`` holding
``X118_DE_time``) are labelled by the catalogue of the Bearing Data Center's tables
(`jaxgear.diagnostics.CWRU_RECORDS`). Other files are skipped.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import re
import sys
import time


def label(name: str) -> dict | None:
    """The record's label from its file name, or None for a name of no known form: a
    CWRU archive name (read from the name), CWRU's own ``<record>.mat`` (the
    catalogue), an MFPT name."""
    import jaxgear as jg

    m = re.match(r"(Inner|Outer)RaceFault_|(baseline)_\d+\.mat$", name)
    if m:  # MFPT: its fault files and its three healthy baselines
        return {"dataset": "mfpt", "end": "-", "fault": (m[1] or "none").lower(),
                "position": None, "size_in": None, "load_hp": None,
                "record": name.removesuffix(".mat")}  # fmt: skip
    return catalogue_label(jg.diagnostics.cwru_label(name))  # archive or download name


def catalogue_label(info) -> dict | None:
    """The label of a `jaxgear.diagnostics.CWRURecord` (None for None)."""
    if info is None:
        return None
    return {"dataset": "cwru", "end": info.end, "fault": info.fault,
            "position": str(info.position) if info.position else None,
            "size_in": info.size_in, "load_hp": info.load_hp,
            "record": str(info.record)}  # fmt: skip


def run(paths, routes=None, pieces: int = 1, confirm: bool = False) -> list[dict]:
    import jaxgear as jg
    from jaxgear.diagnostics import CWRU_SPEED_RANGE_RPM, load

    speed_range = tuple(r / 60.0 for r in CWRU_SPEED_RANGE_RPM)
    opts = {} if routes is None else {"routes": tuple(routes)}
    opts |= {"confirm": True} if confirm else {}
    rows = []
    for p in paths:
        lab = label(p.name)
        if lab is None and p.suffix.lower() == ".mat":  # e.g. B007_0.mat: its variables
            try:
                info = load(p).meta.get("cwru")
            except jg.ParameterError:
                info = None
            lab = catalogue_label(jg.cwru_record(info["record"])) if info else None
        if lab is None:
            print(f"{p.name}: skipped: no CWRU or MFPT record by its name or contents",
                  file=sys.stderr)  # fmt: skip
            continue
        fe = lab["end"] == "FE"
        bearing = "mfpt" if lab["dataset"] == "mfpt" else ("skf6203" if fe else "skf6205")
        try:
            rec = load(p, channel="FE" if fe else None)
        except jg.ParameterError as e:  # a file that cannot be read: its row says why
            rows.append(_error_row(p, lab, bearing, fe, str(e)))
            print(f"{p.name}: error: {e}", file=sys.stderr)
            continue
        n = rec.signal.size // pieces
        for i in range(pieces):
            t = time.perf_counter()
            x = rec.signal[i * n : (i + 1) * n]
            try:
                d = jg.diagnose(x, rec.fs, jg.bearing(bearing), rec.shaft_hz,
                                speed_range=speed_range, **opts)  # fmt: skip
            except jg.ParameterError as e:  # e.g. a piece too short: the others go on
                rows.append(_error_row(p, lab, bearing, fe, str(e), i, pieces))
                print(f"{p.name} [{i + 1}/{pieces}]: error: {e}", file=sys.stderr)
                continue
            rows.append(_row(p, lab, bearing, fe, rec, d, t, i, pieces))
            print(f"{p.name} [{i + 1}/{pieces}]: {d.verdict} ({d.margin_db:.1f} dB)",
                  file=sys.stderr)  # fmt: skip
    return rows


def _error_row(p, lab, bearing, fe, message, i=0, pieces=1) -> dict:
    """The row of a record (or piece) the chain could not diagnose: verdict ``error``,
    counted as not right, with the reason."""
    return {
        "file": p.name if pieces == 1 else f"{p.name} [{i + 1}/{pieces}]",
        **lab,
        "bearing": bearing,
        "channel": "FE" if fe else "DE",
        "verdict": "error",
        "correct": False,
        "error": message,
    }


def _row(p, lab, bearing, fe, rec, d, t, i, pieces) -> dict:
    return {
        "file": p.name if pieces == 1 else f"{p.name} [{i + 1}/{pieces}]",
        **lab,
        "bearing": bearing,
        "channel": "FE" if fe else "DE",
        "verdict": d.verdict,
        "correct": d.verdict == lab["fault"],
        "confidence": d.confidence,
        "margin_db": d.margin_db,
        "route": d.route,
        "band_hz": [round(b) for b in d.band_hz],
        "scores": d.scores,
        "evidence": d.evidence,
        "significance": d.significance,
        "speed": d.speed,
        "notes": rec.meta.get("notes", []),
        "wall_s": round(time.perf_counter() - t, 2),
    }


def _category(r) -> str:
    pos = f"@{r['position']}" if r["position"] else ""
    size = f" {r['size_in']:.3f} in" if r["size_in"] else ""
    load = f" {r['load_hp']} hp" if r["load_hp"] is not None else ""
    return f"{r['dataset']} {r['end']} {r['fault']}{pos}{size}{load}"


def categories(rows) -> dict:
    """Per category (dataset, end, fault@position, size, load): n, correct, and the
    count of each verdict."""
    out = {}
    for r in rows:
        c = out.setdefault(_category(r), {"n": 0, "correct": 0, "verdicts": {}})
        c["n"] += 1
        c["correct"] += int(r["correct"])
        c["verdicts"][r["verdict"]] = c["verdicts"].get(r["verdict"], 0) + 1
    return dict(sorted(out.items()))


def families(rows) -> dict:
    """Per labelled family (the issue's targets: inner, outer, ball, none): n, right,
    wrong family (a fault verdict other than the label) and ``none`` read on a fault."""
    out = {}
    for r in rows:
        c = out.setdefault(
            r["fault"], {"n": 0, "correct": 0, "wrong_family": 0, "none": 0, "error": 0}
        )
        c["n"] += 1
        c["correct"] += int(r["correct"])
        c["wrong_family"] += int(not r["correct"] and r["verdict"] not in ("none", "error"))
        c["error"] += int(r["verdict"] == "error")
        c["none"] += int(r["fault"] != "none" and r["verdict"] == "none")
    return dict(sorted(out.items()))


def markdown(rows) -> str:
    lines = [
        "| record | label | verdict | confidence, margin, null p | route, band | speed |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        if r["verdict"] == "error":
            lines.append(f"| {r['file'].removesuffix('.mat')} | {_category(r)} | error ✗ | "
                         f"{r['error']} | - | - |")  # fmt: skip
            continue
        lead = max(r["scores"], key=r["scores"].get)
        verdict = r["verdict"] if r["verdict"] != "none" else f"none (lead {lead})"
        mark = "" if r["correct"] else " ✗"
        speed = f"{r['speed']['rpm']:.0f} rpm {r['speed']['source']}"
        lines.append(
            f"| {r['file'].removesuffix('.mat')} | {_category(r)} | {verdict}{mark} | "
            f"{r['confidence']}, {r['margin_db']:.1f} dB, p {r['significance']['p']:.2f} | "
            f"{r['route']}, "
            f"{r['band_hz'][0] / 1e3:.3g}-{r['band_hz'][1] / 1e3:.3g} kHz | {speed} |"
        )
    lines += ["", "| category | right | verdicts |", "| --- | --- | --- |"]
    for k, v in categories(rows).items():
        seen = ", ".join(f"{n} {c}" for c, n in sorted(v["verdicts"].items()))
        lines.append(f"| {k} | {v['correct']}/{v['n']} | {seen} |")
    fams = families(rows)
    errors = any(v["error"] for v in fams.values())
    head = "| family | right | wrong family | none |" + (" error |" if errors else "")
    lines += ["", head, "| --- " * (5 if errors else 4) + "|"]
    for k, v in fams.items():
        lines.append(
            f"| {k} | {v['correct']}/{v['n']} | {v['wrong_family']} | {v['none']} |"
            + (f" {v['error']} |" if errors else "")
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", nargs="+", required=True, help="folders of .mat records")
    ap.add_argument("--json", help="write the rows and the category table as JSON")
    ap.add_argument("--markdown", help="write the markdown tables")
    ap.add_argument("--routes", help="comma-separated routes (default: the default chain)")
    ap.add_argument("--pieces", type=int, default=1,
                    help="cut each record into this many disjoint pieces")  # fmt: skip
    ap.add_argument("--confirm", action="store_true",
                    help="raw verdicts must also lead in the random part")  # fmt: skip
    a = ap.parse_args(argv)
    missing = [d for d in a.records if not pathlib.Path(d).is_dir()]
    if missing:
        ap.error(f"no such folder: {', '.join(missing)}")
    paths = sorted({p for d in a.records for p in pathlib.Path(d).rglob("*")
                    if p.suffix.lower() == ".mat" and p.is_file()})  # fmt: skip
    routes = a.routes.split(",") if a.routes else None
    if a.pieces < 1:
        ap.error(f"--pieces must be >= 1, got {a.pieces}")
    if not paths:
        ap.error(f"no .mat file in {', '.join(a.records)}")
    for path, what in ((a.json, "--json"), (a.markdown, "--markdown")):
        if path and not pathlib.Path(path).resolve().parent.is_dir():  # before the run
            ap.error(f"{what} {path}: its folder does not exist")
    rows = run(paths, routes, a.pieces, a.confirm)
    if not rows:
        ap.error(f"no CWRU or MFPT record in {', '.join(a.records)} (by name or catalogue)")
    text = markdown(rows)
    print(text)
    if a.json:
        method = "jaxgear.diagnose " + (f"routes {a.routes}" if routes else "default chain")
        method += ", confirmed in the random part" if a.confirm else ""
        method += f", each record in {a.pieces} pieces" if a.pieces > 1 else ""
        out = {"method": method, "rows": rows,
               "categories": categories(rows), "families": families(rows)}  # fmt: skip
        pathlib.Path(a.json).write_text(json.dumps(out, indent=1, allow_nan=False) + "\n")
    if a.markdown:
        pathlib.Path(a.markdown).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
