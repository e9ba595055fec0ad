"""Summaries, the issue's targets and the printed tables of a bench run (pure formatting)."""
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

from appliance.bench import peers
from appliance.bench.accuracy import CIRCLE, METHODS, MOLT, SLOW_PEERS

PEERS: Tuple[str, ...] = tuple(peers.OPENCV_TRACKERS) + (CIRCLE,)
# issue 3, "Done when"
TIER_TARGETS: Dict[str, Dict[str, float]] = {
    "realistic": {"idf1": 0.995, "mota": 0.99, "motp_px": 0.5, "jaccard": 0.90},
    "hard": {"idf1": 0.98, "mota": 0.97, "jaccard": 0.80},
    # issue 14: the project's own renders under randomised looks, at the realistic bars
    "looks": {"idf1": 0.98, "mota": 0.97, "motp_px": 0.5, "jaccard": 0.85},
}
# issue 14, "Done when": the independent renders (appliance.bench.independent), every modality together
INDEPENDENT_TARGETS: Dict[str, Dict[str, float]] = {
    "realistic": {"idf1": 0.98, "mota": 0.97, "motp_px": 0.5, "jaccard": 0.85},
    "hard": {"idf1": 0.97, "mota": 0.95, "motp_px": 0.8, "jaccard": 0.80},
}
EVENTS_TARGET = 0.95
CORE_FPS_TARGET = 1000.0
CORE_SPEEDUP_TARGET = 10.0
FRAME_FPS_TARGET = 400.0
REAL_PX_TARGET = 3.0
SESSION_LATENCY_S = 1.0  # issue 13: a shot listed at most 1 s after its end is declared
LOWER_IS_BETTER = ("motp_px", "id_switches")
SUMMARY_KEYS = ("idf1", "mota", "motp_px", "jaccard")


def _mean(values: Iterable[Optional[float]]) -> Optional[float]:
    v = [float(x) for x in values if x is not None]
    return sum(v) / len(v) if v else None


def summarise(rows: Sequence[Dict[str, Any]], clips: Optional[Sequence[str]] = None) -> List[Dict[str, Any]]:
    """Accuracy rows -> one entry per (tier, modality, method): means of the metrics over the
    clips the method ran on (or over ``clips`` only), summed ID switches, mean fps, errors."""
    groups: Dict[Tuple[str, str, str], List[Dict[str, Any]]] = {}
    for r in rows:
        if clips is not None and r["clip"] not in clips:
            continue
        groups.setdefault((r["tier"], r["modality"], r["method"]), []).append(r)
    order = {m: k for k, m in enumerate(METHODS)}
    tiers = {"clean": 0, "realistic": 1, "hard": 2, "halfrate": 3, "looks": 4}
    out = []
    for (tier, modality, method), rs in sorted(groups.items(), key=lambda kv: (tiers.get(kv[0][0], 9), kv[0][1],
                                                                                order.get(kv[0][2], 99))):
        ok = [r for r in rs if "error" not in r]
        entry: Dict[str, Any] = {"tier": tier, "modality": modality, "method": method, "clips": len(ok),
                                 "clip_names": [r["clip"] for r in ok]}
        for k in SUMMARY_KEYS:
            entry[k] = _mean(r.get(k) for r in ok)
        entry["id_switches"] = sum(int(r.get("id_switches") or 0) for r in ok) if ok else None
        entry["fps"] = _mean(r.get("fps") for r in ok)
        errs = sorted({r["error"] for r in rs if "error" in r})
        if errs:
            entry["errors"] = errs
        out.append(entry)
    return out


def _better(a: Optional[float], b: Optional[float], key: str) -> bool:
    """molt's figure a is at least as good as the peer's b."""
    if b is None:
        return True
    if a is None:
        return False
    return a <= b if key in LOWER_IS_BETTER else a >= b


def _ahead(rows: Sequence[Dict[str, Any]], peers_: Sequence[str], suffix: str, add) -> None:
    """molt against each peer of ``peers_`` on the clips both ran, per tier and modality."""
    for e in summarise(rows):
        if e["method"] not in peers_ or not e["clips"]:
            continue
        mine = [m for m in summarise(rows, e["clip_names"])
                if m["method"] == MOLT and m["tier"] == e["tier"] and m["modality"] == e["modality"]]
        if not mine or not mine[0]["clips"]:
            continue
        lost = [k for k in SUMMARY_KEYS + ("id_switches",) if not _better(mine[0].get(k), e.get(k), k)]
        add(f"{e['tier']} {e['modality']} molt ahead of {e['method']}{suffix}", "behind on " + ", ".join(lost) if lost else
            "ahead on every metric", not lost)


def targets(accuracy_rows: Sequence[Dict[str, Any]], real_rows: Sequence[Dict[str, Any]],
            speed: Optional[Dict[str, Any]], system: Optional[Dict[str, Any]],
            window_rows: Sequence[Dict[str, Any]] = (), sessions: Optional[Dict[str, Any]] = None,
            independent: Optional[Dict[str, Any]] = None) -> List[Dict[str, Any]]:
    """Each "Done when" criterion the run can judge: {"target", "value", "ok"}. window_rows:
    the slow peers' window rows (``accuracy.run_methods``), where they are compared with molt.
    sessions: the sessions section (``session_runner.run_sessions``). independent: the accuracy
    section's independent block (``appliance.bench.independent``)."""
    res: List[Dict[str, Any]] = []

    def add(name: str, value: Any, ok: Optional[bool]) -> None:
        res.append({"target": name, "value": value, "ok": ok})

    summary = summarise(accuracy_rows)
    for e in summary:
        if e["method"] == MOLT and e["tier"] in TIER_TARGETS and e.get("errors"):
            # a clip molt could not track (no baize, too few balls) is a miss, not a clip left out of the means
            ran = len([r for r in accuracy_rows if r["method"] == MOLT and r["tier"] == e["tier"]
                       and r["modality"] == e["modality"] and "window" not in r])
            add(f"{e['tier']} {e['modality']} molt tracks every clip", f"{ran - e['clips']} of {ran} failed: "
                + "; ".join(e["errors"]), False)
        if e["method"] != MOLT or e["tier"] not in TIER_TARGETS or not e["clips"]:
            continue
        for k, goal in TIER_TARGETS[e["tier"]].items():
            v = e.get(k)
            ok = None if v is None else (v <= goal if k in LOWER_IS_BETTER else v >= goal)
            add(f"{e['tier']} {e['modality']} molt {k} {'<=' if k in LOWER_IS_BETTER else '>='} {goal}", v, ok)
    for e in (independent or {}).get("summary", []):
        if e["modality"] != "all" or e["tier"] not in INDEPENDENT_TARGETS or not e["clips"]:
            continue
        for k, goal in INDEPENDENT_TARGETS[e["tier"]].items():
            v = e.get(k)
            ok = None if v is None else (v <= goal if k in LOWER_IS_BETTER else v >= goal)
            add(f"independent {e['tier']} molt {k} {'<=' if k in LOWER_IS_BETTER else '>='} {goal}", v, ok)
        for k in ("precision", "recall"):
            v = e["events"][k]
            add(f"independent {e['tier']} events {k} (not breaks) >= {EVENTS_TARGET}", v,
                None if v is None else v >= EVENTS_TARGET)
    # ahead of every peer on every metric, on the clips both ran (the slow peers: on their window)
    _ahead(accuracy_rows, PEERS, "", add)
    if window_rows:
        n = max(r["window"][1] - r["window"][0] + 1 for r in window_rows)
        _ahead(window_rows, SLOW_PEERS, f" ({n}-frame window)", add)
    for r in real_rows:
        if r["method"] == MOLT and "error" not in r:
            add(f"real {r['clip']} molt keyframes within {REAL_PX_TARGET:g} px",
                f"{r['within_3px']}/{r['keyframes']} (max {_fmt(r['max_px'])} px, {r['missing']} missing)",
                r["within_3px"] == r["keyframes"])
        elif r["method"] == MOLT:
            add(f"real {r['clip']} molt keyframes within {REAL_PX_TARGET:g} px", r["error"], False)
    if speed:
        core = speed.get("core_fps", {})
        paper = speed.get("paper_faithful_core_fps", {})
        if "snooker" in core:
            add(f"snooker core >= {CORE_FPS_TARGET:g} fps (1 thread)", core["snooker"], core["snooker"] >= CORE_FPS_TARGET)
            sp = core["snooker"] / max(paper.get("snooker") or 1e-9, 1e-9)
            add(f"snooker core >= {CORE_SPEEDUP_TARGET:g}x paper-faithful", sp, sp >= CORE_SPEEDUP_TARGET)
        an = speed.get("analysis") or {}
        if an.get("break_s") is not None:
            add(f"30 s 22-ball break analysed <= {an.get('budget_s', 0.3):g} s (1 thread)", an["break_s"],
                an["break_s"] <= an.get("budget_s", 0.3))
        fr = speed.get("frame_fps", {})
        if "snooker" in fr:
            add(f"snooker frame path >= {FRAME_FPS_TARGET:g} fps (1 thread)", fr["snooker"], fr["snooker"] >= FRAME_FPS_TARGET)
        for f, per in sorted((speed.get("frame_fps_by_format") or {}).items()):
            if "snooker" in per:
                add(f"snooker frame path, {f}{' (default)' if f == speed.get('frame_fps_format') else ''}, "
                    f">= {FRAME_FPS_TARGET:g} fps", per["snooker"], per["snooker"] >= FRAME_FPS_TARGET)
    if system:
        rss = system.get("rss_shot_peak_mb") or system.get("rss_peak_mb")
        add(f"daemon RSS during a snooker shot < {system['rss_limit_mb']:g} MB", rss,
            None if rss is None else rss < system["rss_limit_mb"])
        lat = system.get("latency_max_s")
        add(f"shot end to listed < {system['latency_limit_s']:g} s", lat, None if lat is None else lat < system["latency_limit_s"])
        add("frames dropped at 20 fps (shots)", system.get("frames_dropped_in_shots"),
            system.get("frames_dropped_in_shots") == 0)
        if "shots_missed" in system:
            wrong = len(system["shots_missed"]) + len(system.get("shots_invented") or [])
            add("daemon: shots missed + invented (start 3, end 10 frames)", wrong, wrong == 0)
        load = system.get("http_load") or {}
        if "frames_dropped_during" in load:
            add("frames dropped under 50-client HTTP load", load["frames_dropped_during"],
                load["frames_dropped_during"] == 0 if load["frames_dropped_during"] is not None else None)
    if sessions and "error" not in sessions:
        groups = [(f"club {m}", e) for m, e in sorted((sessions.get("by_modality") or {}).items())]
        ind = sessions.get("independent") or {}
        if "skipped" not in ind and ind:
            groups.append(("independent", ind))
        for name, e in groups:
            if not e.get("truth"):
                continue
            add(f"sessions {name}: every shot stored, start 3 / end 10 frames, none merged or invented",
                f"{e['within']}/{e['truth']} ({e['merged']} merged, {e['split']} split, {e['missed']} missed, "
                f"{e['invented']} invented)", e["within"] == e["truth"] and e["invented"] == 0)
            lat = (e.get("latency_s") or {}).get("worst")
            add(f"sessions {name}: listed <= {SESSION_LATENCY_S:g} s after the end is declared (worst)", lat,
                None if lat is None else lat <= SESSION_LATENCY_S)
    return res


def _fmt(v: Any, nd: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.{nd}f}" if abs(v) < 1e4 else f"{v:.0f}"
    return str(v)


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> List[str]:
    cells = [[str(h) for h in headers]] + [[_fmt(c) if not isinstance(c, str) else c for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.ljust(widths[i]) if i < 3 else c.rjust(widths[i]) for i, c in enumerate(r)).rstrip()
             for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return lines


def _accuracy_table(summary: List[dict]) -> List[str]:
    """The accuracy table's lines: one row per tier, modality and method of a summary."""
    rows = []
    for e in summary:
        note = "; ".join(e.get("errors", []))[:70] if not e["clips"] else ""
        rows.append([e["tier"], e["modality"], e["method"], e["clips"], e["idf1"], e["mota"], e["motp_px"],
                     e["jaccard"], e["id_switches"], e["fps"], note])
    return _table(["tier", "modality", "method", "clips", "IDF1", "MOTA", "MOTP px", "Jaccard", "IDSW", "fps",
                   "note"], rows)


def _sessions_row(name: str, e: Dict[str, Any]) -> List[Any]:
    se, ee = e.get("start_error") or {}, e.get("end_error") or {}
    lat, an = e.get("latency_s") or {}, e.get("analysis_s") or {}
    return [name, e.get("sessions"), "", f"{e['found']}/{e['truth']}", e["within"], e["merged"], e["split"],
            e["missed"], e["invented"], _frames(se.get("median")), _frames(se.get("worst")), _frames(ee.get("median")),
            _frames(ee.get("worst")),
            lat.get("median"), lat.get("worst"), an.get("median"), an.get("worst")]


def _frames(v: Optional[float]) -> str:
    """A frame error: signed, whole frames when whole."""
    if v is None:
        return "-"
    return f"{int(v):+d}" if float(v).is_integer() else f"{v:+.1f}"


def _sessions_table(ses: Dict[str, Any]) -> List[str]:
    """The sessions section's lines: one row per modality of rendered club sessions, then the
    independent renderer's session clips one by one and together."""
    if ses.get("error"):
        return [f"Sessions: failed ({ses['error']})"]
    st = ses.get("settings") or {}
    out = [f"Sessions through the daemon (file: source at 20 fps{'' if st.get('realtime', True) else ', lossless'}): "
           f"shots found / true, within 3 start / 10 end frames, merged, split, missed (true shots), invented "
           f"(stored); start/end errors in frames (stored - true: median, worst); listed: s from the end declared "
           f"to the store listing; analysis: s from the last frame tracked to the reconstruction ready (median, worst)"]
    head = ["sessions", "n", "", "found", "within", "merged", "split", "missed", "invented", "start med",
            "start worst", "end med", "end worst", "listed med", "listed worst", "analysis med", "analysis worst"]
    rows = [_sessions_row(f"club {m} ({st.get('tier', '')}, {st.get('shots', '')} shots)", e)
            for m, e in sorted((ses.get("by_modality") or {}).items())]
    ind = ses.get("independent") or {}
    if ind.get("skipped"):
        out += _table(head, rows)
        out.append(f"Independent session clips: skipped ({ind['skipped']})")
        return out
    for r in ses.get("independent_rows") or []:
        if "score" in r:
            e = dict(r["score"], sessions=1, latency_s={"median": _median(r["latency_s"]), "worst": _worst(r["latency_s"])},
                     analysis_s={"median": _median(r["analysis_s"]), "worst": _worst(r["analysis_s"])},
                     start_error={"median": _median(r["score"]["start_errors"]), "worst": _worst(r["score"]["start_errors"], True)},
                     end_error={"median": _median(r["score"]["end_errors"]), "worst": _worst(r["score"]["end_errors"], True)})
            rows.append(_sessions_row(r["name"], e))
        else:
            rows.append([r["name"], 1, "", r.get("error", "")[:60]] + [""] * 13)
    if ind:
        rows.append(_sessions_row("independent, all", ind))
    out += _table(head, rows)
    for m, e in sorted((ses.get("by_modality") or {}).items()):
        if e.get("render_s_mean") is not None:
            why = ", ".join(f"{n} during {k}" for k, n in sorted((e.get("invented_during") or {}).items()))
            out.append(f"  club {m}: {_fmt(e.get('frames_mean'), 0)} frames a session on average, rendered in "
                       f"{_fmt(e['render_s_mean'], 1)} s each; frames dropped {e.get('frames_dropped')}"
                       + (f"; invented shots: {why}" if why else ""))
        if e.get("errors"):
            out.append(f"  club {m}: errors: {'; '.join(e['errors'])[:200]}")
    return out


def _median(values: Sequence[Optional[float]]) -> Optional[float]:
    v = sorted(float(x) for x in values if x is not None)
    if not v:
        return None
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def _worst(values: Sequence[Optional[float]], by_abs: bool = False) -> Optional[float]:
    v = [float(x) for x in values if x is not None]
    if not v:
        return None
    return max(v, key=abs) if by_abs else max(v)


def render(result: Dict[str, Any]) -> str:
    """The printed report of a bench result (the dict written to the JSON file)."""
    out: List[str] = []
    acc = result.get("accuracy")
    if acc is not None:
        out.append("Accuracy on rendered shots (means over clips; IDSW summed; fps: tracking only, per CPU second, 1 thread)")
        chosen = (result.get("args") or {}).get("methods")
        if chosen is not None and set(chosen) != set(METHODS):
            out.append("not run: " + ", ".join(m for m in METHODS if m not in chosen)
                       + (" (left out by --quick; name them in --methods)" if result["args"].get("quick") else ""))
        if acc.get("window_summary"):
            out.append(f"{', '.join(SLOW_PEERS)}: on a window of each clip only, in the next table")
        out += _accuracy_table(acc["summary"])
        out.append("")
        if acc.get("window_summary"):
            n = acc.get("slow_peer_frames") or "N"
            out.append(f"The same on a {n}-frame window from 2 frames before the strike, where the slow OpenCV "
                       f"trackers ({', '.join(SLOW_PEERS)}) ran alone; every other method's whole-clip run is cut to "
                       f"that window")
            out += _accuracy_table(acc["window_summary"])
            out.append("")
        ind = acc.get("independent")
        if ind is not None:
            from appliance.bench.independent import TABLE_HEADERS, table_rows
            if ind.get("skipped"):
                out.append(f"Independent renders: skipped ({ind['skipped']})")
            else:
                out.append(f"Independent renders ({ind['folder']}): molt track with the modality only; events "
                           f"(collision, cushion, pot within 2 frames) pooled, other shots and breaks apart; false "
                           f"seen: positions reported seen over a radius off")
                out += _table(TABLE_HEADERS, table_rows(ind["summary"]))
            out.append("")
    real = result.get("real")
    if real is not None:
        if real.get("skipped"):
            out.append(f"Real clips: skipped ({real['skipped']})")
        else:
            out.append(f"Real overhead snooker clips: keyframe errors (px; within {REAL_PX_TARGET:g} px / scored)")
            rows = []
            for r in real["rows"]:
                if "error" in r:
                    rows.append([r["clip"], r["method"], "-", "-", "-", "-", "-", r["error"][:70]])
                else:
                    rows.append([r["clip"], r["method"], f"{r['within_3px']}/{r['keyframes']}", r["mean_px"],
                                 r["max_px"], r["missing"], r.get("fps"), ""])
            out += _table(["clip", "method", "", "within", "mean px", "max px", "missing", "fps", "note"],
                          [[r[0], r[1], ""] + r[2:] for r in rows])
        out.append("")
    speed = result.get("speed")
    if speed is not None:
        if speed.get("error"):
            out.append(f"Speed: failed ({speed['error']})")
        else:
            out.append("Speed on one thread (NUMBA_NUM_THREADS=1), JIT excluded")
            fmt = speed.get("frame_fps_format", "MJPG")
            rows = []
            for m in sorted(speed["core_fps"]):
                rows.append([m, speed["clip"].get(m, ""), "", speed["core_fps"][m], speed["paper_faithful_core_fps"][m],
                             speed["speedup"][m], speed["frame_fps"][m]])
            out += _table(["modality", "clip", "", "core fps", "paper fps", "speedup", f"frame fps ({fmt})"], rows)
            by_fmt = speed.get("frame_path_ms_by_format") or {fmt: speed.get("frame_path_ms", {})}
            fps_fmt = speed.get("frame_fps_by_format") or {fmt: speed["frame_fps"]}
            rows = []
            for f in sorted(by_fmt):
                for m in sorted(by_fmt[f]):
                    ms = by_fmt[f][m]
                    rows.append([m, f + (" (default)" if f == fmt else ""), "", fps_fmt.get(f, {}).get(m),
                                 ms.get("decode_ms"), ms.get("motion_ms"), ms.get("track_ms"), ms.get("wall_fps")])
            out.append("Per-frame path by camera format: " + speed.get("frame_path_what", "decode, motion, feed"))
            out += _table(["modality", "format", "", "frame fps", "decode ms", "motion ms", "track ms", "wall fps"],
                          rows)
            out += _analysis_lines(speed.get("analysis"))
            j = speed.get("jit", {})
            out.append(f"JIT ({j.get('what', '')}): cold {_fmt(j.get('cold_s'), 1)} s, warm cache "
                       f"{_fmt(j.get('warm_s'), 1)} s, the same work compiled {_fmt(j.get('steady_s'), 2)} s")
        out.append("")
    system = result.get("system")
    if system is not None:
        if system.get("error"):
            out.append(f"System: failed ({system['error']})")
        else:
            load = system.get("http_load", {})
            out.append("Daemon (molt run, file: source of a rendered snooker session at 20 fps)")
            out.append(f"  resident memory: peak {_fmt(system.get('rss_peak_mb'), 0)} MB, during shots "
                       f"{_fmt(system.get('rss_shot_peak_mb'), 0)} MB (limit {system['rss_limit_mb']:g} MB)"
                       + (f"; anonymous {_fmt(system['rss_shot_peak_anon_mb'], 0)} + file "
                          f"{_fmt(system.get('rss_shot_peak_file_mb'), 0)} MB" if system.get("rss_shot_peak_anon_mb") else ""))
            lats = ", ".join(_fmt(s["latency_s"], 3) for s in system.get("shots", []))
            out.append(f"  shots stored {system.get('shots_stored')} of {len(system['session']['truth_shots'])}; "
                       f"shot end to listed: {lats or '-'} s; frames dropped in shots: {system.get('frames_dropped_in_shots')}")
            if "shots_missed" in system:
                out.append(f"  missed {system['shots_missed'] or 'none'}, invented {system['shots_invented'] or 'none'}; "
                           f"frames dropped by the capture ring {_fmt(system.get('frames_dropped_capture'))}, "
                           f"by the tracking ring {_fmt(system.get('frames_dropped_tracking'))}")
            if "p50_ms" in load:
                out.append(f"  HTTP load: {load['clients']} clients {load['duration_s']:.1f} s, {load['ok']} ok, "
                           f"{load['errors']} errors, p50 {_fmt(load['p50_ms'], 1)} ms, p99 {_fmt(load['p99_ms'], 1)} ms, "
                           f"frames dropped meanwhile {_fmt(load.get('frames_dropped_during'))}"
                           + (f" (capture {_fmt(load['frames_dropped_during_capture'])}, tracking "
                              f"{_fmt(load.get('frames_dropped_during_tracking'))})"
                              if "frames_dropped_during_capture" in load else ""))
            else:
                out.append(f"  HTTP load: {load.get('skipped', '-')}")
        out.append("")
    ses = result.get("sessions")
    if ses is not None:
        out += _sessions_table(ses)
        out.append("")
    tg = result.get("targets") or []
    if tg:
        out.append("Targets (issues 3, 4, 5, 14)")
        out += _table(["target", "value", "ok"], [[t["target"], _fmt(t["value"]), {True: "PASS", False: "FAIL",
                                                                                     None: "?"}[t["ok"]]] for t in tg])
    return "\n".join(out)


def _analysis_lines(an: Optional[Dict[str, Any]]) -> List[str]:
    """The shot analysis' time per clip, median and worst, the break case, with Nano estimates."""
    if not an:
        return []
    k = an.get("nano_factor", 4.5)
    out = [f"Shot analysis (smoothing, events, figures), CPU s on one thread; Nano estimate x{k:g}"]
    rows = []
    for label, s in sorted((an.get("per_clip_s") or {}).items()):
        rows.append([label, (an.get("balls") or {}).get(label), "", s, s * k])
    rows.append(["median over the clips", "", "", an.get("median_s"), an.get("nano_median_s")])
    rows.append(["worst over the clips", "", "", an.get("worst_s"), an.get("nano_worst_s")])
    rows.append([an.get("break_what", "break"), an.get("break_balls"), "", an.get("break_s"), an.get("nano_break_s")])
    out += _table(["shot", "balls", "", "analysis s", "Nano s"], rows)
    return out
