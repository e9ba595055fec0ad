/* The viewer's 2D panels, drawn from shot.json (molt-shot/1): the top-view SVG of every ball's
 * path, the list of balls (distance travelled, potted or not), the events timeline and summary,
 * and the history list. No network access here: viewer.js fetches and calls these. */
"use strict";

(function () {
  const SVG_NS = "http://www.w3.org/2000/svg";
  // The same display colours as molt_core.table.DISPLAY_RGB.
  const COLOURS = {
    white: [0.95, 0.95, 0.92], black: [0.05, 0.05, 0.05], red: [0.80, 0.05, 0.05],
    yellow: [0.95, 0.80, 0.10], green: [0.05, 0.50, 0.20], brown: [0.45, 0.25, 0.10],
    blue: [0.10, 0.20, 0.80], pink: [0.95, 0.55, 0.65],
  };

  function css(colour) {
    const rgb = COLOURS[colour] || [0.7, 0.7, 0.7];
    return "rgb(" + rgb.map((c) => Math.round(c * 255)).join(",") + ")";
  }

  function el(tag, attrs, text) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
    if (text !== undefined) node.textContent = text;
    return node;
  }

  function svgEl(tag, attrs) {
    const node = document.createElementNS(SVG_NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, String(v));
    return node;
  }

  /** Distance travelled on the table (mm) and the first potted frame of one ball. */
  function ballFacts(ball) {
    let dist = 0;
    let pottedFrame = null;
    let prev = null;
    for (const p of ball.track) {
      if (p.state === "potted") {
        if (pottedFrame === null) pottedFrame = p.frame;
        continue;
      }
      if (prev) dist += Math.hypot(p.x_mm - prev.x_mm, p.y_mm - prev.y_mm);
      prev = p;
    }
    return { distanceMm: dist, pottedFrame: pottedFrame };
  }

  /** The position (mm) of a ball at a source frame number (linear between samples). */
  function positionAt(ball, frame) {
    const tr = ball.track;
    if (!tr.length) return null;
    if (frame <= tr[0].frame) return tr[0];
    for (let i = 1; i < tr.length; i++) {
      if (tr[i].frame >= frame) {
        const a = tr[i - 1], b = tr[i];
        const u = (frame - a.frame) / Math.max(1, b.frame - a.frame);
        return { x_mm: a.x_mm + u * (b.x_mm - a.x_mm), y_mm: a.y_mm + u * (b.y_mm - a.y_mm),
                 state: u < 1 ? a.state : b.state };
      }
    }
    return tr[tr.length - 1];
  }

  function drawPaths(svg, shot) {
    while (svg.firstChild) svg.removeChild(svg.firstChild);
    const [L, W] = shot.baize.size_mm;
    svg.setAttribute("viewBox", [-40, -40, L + 80, W + 80].join(" "));
    svg.appendChild(svgEl("rect", { x: -40, y: -40, width: L + 80, height: W + 80, rx: 30, class: "rail" }));
    svg.appendChild(svgEl("rect", { x: 0, y: 0, width: L, height: W, class: "baize" }));
    const markers = {};
    for (const ball of shot.balls) {
      const onTable = ball.track.filter((p) => p.state !== "potted");
      if (onTable.length > 1) {
        svg.appendChild(svgEl("polyline", {
          points: onTable.map((p) => p.x_mm.toFixed(1) + "," + p.y_mm.toFixed(1)).join(" "),
          class: "path", stroke: css(ball.colour),
        }));
      }
      const r = ball.radius_mm || (shot.modality === "snooker" ? 26.25 : 28.5);
      const start = ball.track[0];
      if (start) {
        svg.appendChild(svgEl("circle", { cx: start.x_mm, cy: start.y_mm, r: r, class: "start", stroke: css(ball.colour) }));
      }
      const m = svgEl("circle", { cx: start ? start.x_mm : 0, cy: start ? start.y_mm : 0, r: r,
                                  fill: css(ball.colour), class: "ball", "data-ball": ball.id });
      const title = svgEl("title");
      title.textContent = ball.id;
      m.appendChild(title);
      svg.appendChild(m);
      markers[ball.id] = m;
    }
    return markers;
  }

  function moveMarkers(markers, shot, frame) {
    for (const ball of shot.balls) {
      const m = markers[ball.id];
      const p = positionAt(ball, frame);
      if (!m || !p) continue;
      m.setAttribute("cx", p.x_mm.toFixed(1));
      m.setAttribute("cy", p.y_mm.toFixed(1));
      m.style.opacity = p.state === "potted" ? "0.25" : "1";
    }
  }

  /** The smoothed figures of one ball from the insights summary (summary.balls[id]), or null. */
  function ballFigures(shot, id) {
    const s = shot.summary && shot.summary.balls;
    return s && typeof s === "object" && s[id] && typeof s[id] === "object" ? s[id] : null;
  }

  function fillBalls(tbody, shot, f0) {
    tbody.textContent = "";
    // Travelled: the smoothed distance where the summary has it (the raw track adds up jitter).
    const rows = shot.balls.map((b) => {
      const facts = ballFacts(b);
      const fig = ballFigures(shot, b.id);
      if (fig && typeof fig.distance_mm === "number") facts.distanceMm = fig.distance_mm;
      facts.peak = fig && typeof fig.peak_speed_m_s === "number" ? fig.peak_speed_m_s : null;
      facts.initial = fig && typeof fig.initial_speed_m_s === "number" ? fig.initial_speed_m_s : null;
      return { ball: b, facts: facts };
    });
    rows.sort((a, b) => b.facts.distanceMm - a.facts.distanceMm);
    for (const { ball, facts } of rows) {
      const tr = el("tr", { "data-ball": ball.id });
      const name = el("td");
      const dot = el("span", { class: "dot", style: "background:" + css(ball.colour) });
      name.appendChild(dot);
      name.appendChild(document.createTextNode(" " + ball.id.replace(/_/g, " ")));
      tr.appendChild(name);
      tr.appendChild(el("td", { class: "num" }, (facts.distanceMm / 1000).toFixed(2) + " m"));
      tr.appendChild(el("td", { class: "num speed" }, facts.peak === null || facts.peak === 0 ? "\u2013"
        : facts.peak.toFixed(2) + " m/s"));
      const potted = facts.pottedFrame === null ? "no"
        : "yes, at " + ((facts.pottedFrame - f0) / shot.fps).toFixed(1) + " s";
      tr.appendChild(el("td", { class: facts.pottedFrame === null ? "" : "potted" }, potted));
      tbody.appendChild(tr);
    }
  }

  function describeEvent(ev) {
    const balls = (ev.balls || []).map((b) => String(b).replace(/_/g, " "));
    switch (ev.type) {
      case "strike": return "Cue strikes " + (balls[0] || "the cue ball");
      case "collision": return balls.join(" hits ");
      case "cushion": return (balls[0] || "A ball") + " hits a cushion";
      case "pot": return (balls[0] || "A ball") + " potted" + (ev.pocket !== undefined ? " (pocket " + ev.pocket + ")" : "");
      case "rest": return (balls.length ? balls.join(", ") : "Balls") + " at rest";
      default: return String(ev.type || "event") + (balls.length ? ": " + balls.join(", ") : "");
    }
  }

  const nice = (id) => String(id).replace(/_/g, " ");
  const num = (v, nd) => (typeof v === "number" && isFinite(v) ? v.toFixed(nd) : null);

  /** [label, text] rows of the insights summary a player cares about (molt-insights/1 keys). */
  function summaryRows(s) {
    const rows = [];
    const add = (label, value) => { if (value !== null && value !== undefined && value !== "") rows.push([label, String(value)]); };
    add("Cue ball", s.cue_ball ? nice(s.cue_ball) : null);
    if (s.strike) add("Strike speed", num(s.strike.speed_m_s, 2) && num(s.strike.speed_m_s, 2) + " m/s");
    if (s.first_contact) {
      const cut = num(s.first_contact.cut_angle_deg, 0);
      add("First contact", nice(s.first_contact.ball) + (cut !== null ? " (cut " + cut + "\u00b0)" : ""));
    }
    add("Collisions", s.n_collisions);
    add("Cushions", s.n_cushions);
    if (Array.isArray(s.potted)) {
      add("Potted", s.potted.length ? s.potted.map((p) => nice(p.ball) + (p.pocket !== undefined ? " (pocket " + p.pocket + ")" : "")).join(", ") : "none");
    }
    if (Array.isArray(s.fouls)) {
      add("Fouls", s.fouls.length ? s.fouls.map((f) => (typeof f === "string" ? f : nice(f.type || f.kind || "foul"))).join(", ") : "none");
    }
    add("Duration", num(s.duration_s, 1) && num(s.duration_s, 1) + " s");
    const known = new Set(["schema", "fps", "noise_mm", "cue_ball", "strike", "first_contact", "n_collisions",
                           "n_cushions", "potted", "fouls", "duration_s", "balls", "cue_path_after_contact_mm"]);
    for (const [k, v] of Object.entries(s)) {
      if (known.has(k) || v === null || typeof v === "object") continue;
      add(nice(k), typeof v === "number" ? String(Math.round(v * 100) / 100) : v);
    }
    return rows;
  }

  function fillEvents(panel, list, summaryEl, shot, f0, onSeek) {
    list.textContent = "";
    summaryEl.textContent = "";
    const events = Array.isArray(shot.events) ? shot.events : [];
    const summary = shot.summary && typeof shot.summary === "object" ? shot.summary : null;
    panel.hidden = !events.length && !summary;
    if (summary) {
      for (const [label, value] of summaryRows(summary)) {
        summaryEl.appendChild(el("dt", {}, label));
        summaryEl.appendChild(el("dd", {}, value));
      }
    }
    for (const ev of events) {
      const t = typeof ev.frame === "number" ? (ev.frame - f0) / shot.fps : Number(ev.t_s || 0);
      const li = el("li", { class: "event " + (ev.type || "") });
      const b = el("button", { type: "button", class: "link" }, t.toFixed(2) + " s");
      b.addEventListener("click", () => onSeek(Math.max(0, t)));
      li.appendChild(b);
      li.appendChild(document.createTextNode(" " + describeEvent(ev)));
      list.appendChild(li);
    }
  }

  function localTime(iso) {
    const d = new Date(iso);
    return isNaN(d) ? String(iso) : d.toLocaleString([], { dateStyle: "short", timeStyle: "medium" });
  }

  function historyItem(meta, currentId, onPick) {
    const li = el("li", { class: "shot" + (meta.id === currentId ? " current" : ""), "data-id": meta.id });
    const a = el("a", { href: "/shots/" + meta.id });
    a.appendChild(el("img", { src: "/api/shots/" + meta.id + "/thumbnail.png", alt: "", loading: "lazy",
                              width: "96", height: "50" }));
    const text = el("span", { class: "what" });
    text.appendChild(el("strong", {}, localTime(meta.created_at)));
    const bits = [meta.modality, meta.n_potted + " potted"];
    if (meta.duration_s) bits.push(meta.duration_s.toFixed(1) + " s");
    if (meta.end_reason === "max_duration") bits.push(cutText(meta));
    text.appendChild(el("span", { class: "muted" }, bits.join(" \u00b7 ")));
    a.appendChild(text);
    if (meta.pinned) a.appendChild(el("span", { class: "pin", title: "pinned: kept" }, "\u2605 pinned"));
    a.addEventListener("click", (e) => {
      if (e.metaKey || e.ctrlKey) return;
      e.preventDefault();
      onPick(meta.id);
    });
    li.appendChild(a);
    return li;
  }

  /** What a player reads for a shot stored cut at the box's limit ([shot] max_shot_s). */
  function cutText(meta) {
    return typeof meta.cut_at_s === "number" ? "cut at the " + meta.cut_at_s + " s limit" : "cut at the time limit";
  }

  window.MoltPanels = { css, drawPaths, moveMarkers, fillBalls, fillEvents, historyItem, ballFacts,
                        ballFigures, positionAt, localTime, svgEl, el, describeEvent, cutText };
})();
