/* What the box computed about the shot, shown: the pockets, contact points and cushion hits on
 * the 2D view (positions from shot.json: baize.pockets, events[].x_mm/y_mm), the carom block
 * (summary.carom: points, cushions before the last ball) and the speed-over-time plot of the cue
 * ball and of the ball picked in the table (summary.balls[id].speed_m_s: [[frame, m/s], ...]).
 * Hooks into viewer.js through window.moltViewer.hooks. */
"use strict";

(function () {
  const P = window.MoltPanels;
  const V = window.moltViewer;
  const $ = (id) => document.getElementById(id);
  const nice = (id) => String(id).replace(/_/g, " ");
  const PLOT = { w: 320, h: 130, left: 34, right: 8, top: 8, bottom: 22 };

  /* ---------- the 2D view: pockets under the paths, events over them ---------- */
  function drawTableMarks(svg, shot) {
    for (const g of svg.querySelectorAll("g.pockets, g.marks")) g.remove();
    const baize = svg.querySelector(".baize");
    const pockets = P.svgEl("g", { class: "pockets" });
    for (const p of (shot.baize && shot.baize.pockets) || []) {
      pockets.appendChild(P.svgEl("circle", { cx: p.x_mm, cy: p.y_mm, r: p.radius_mm, class: "pocket",
                                              "data-kind": p.kind }));
    }
    if (baize && baize.nextSibling) svg.insertBefore(pockets, baize.nextSibling);
    else svg.appendChild(pockets);
    const marks = P.svgEl("g", { class: "marks" });
    const s = 22;
    for (const e of Array.isArray(shot.events) ? shot.events : []) {
      if (typeof e.x_mm !== "number" || typeof e.y_mm !== "number") continue;
      const x = e.x_mm, y = e.y_mm;
      let node = null;
      if (e.type === "collision") {
        node = P.svgEl("circle", { cx: x, cy: y, r: s, class: "mark contact" });
      } else if (e.type === "cushion") {
        node = P.svgEl("path", { d: `M${x},${y - s}L${x + s},${y}L${x},${y + s}L${x - s},${y}Z`, class: "mark cushion" });
      } else if (e.type === "pot") {
        node = P.svgEl("path", { d: `M${x - s},${y - s}L${x + s},${y + s}M${x - s},${y + s}L${x + s},${y - s}`,
                                 class: "mark pot" });
      } else if (e.type === "strike") {
        node = P.svgEl("path", { d: `M${x},${y - s}L${x + s * 0.87},${y + s / 2}L${x - s * 0.87},${y + s / 2}Z`,
                                 class: "mark strike" });
      }
      if (!node) continue;
      node.setAttribute("data-frame", String(e.frame));
      const title = P.svgEl("title");
      title.textContent = P.describeEvent(e);
      node.appendChild(title);
      marks.appendChild(node);
    }
    const firstBall = svg.querySelector("circle.ball");
    if (firstBall) svg.insertBefore(marks, firstBall);
    else svg.appendChild(marks);
  }

  /* ---------- the carom block ---------- */
  function fillCarom(shot) {
    const block = $("carom");
    const dl = $("carom-facts");
    dl.textContent = "";
    const c = shot.summary && shot.summary.carom;
    block.hidden = !c || typeof c !== "object";
    if (block.hidden) return;
    const rows = [
      ["Point", c.point_made ? "made" : "not made"],
      ["Cushions before the last ball", c.cushions_before_second === null || c.cushions_before_second === undefined
        ? "\u2013 (did not reach it)" : String(c.cushions_before_second)],
      ["First ball hit", c.first_object ? nice(c.first_object) : "none"],
      ["Second ball hit", c.second_object ? nice(c.second_object) : "none"],
      ["Cue ball cushions", String(c.cue_cushions || 0)],
    ];
    for (const [k, v] of rows) {
      dl.appendChild(P.el("dt", {}, k));
      dl.appendChild(P.el("dd", { class: k === "Point" ? (c.point_made ? "made" : "missed") : "" }, v));
    }
  }

  /* ---------- speed over time ---------- */
  function series(shot, id) {
    const fig = P.ballFigures(shot, id);
    return fig && Array.isArray(fig.speed_m_s) ? fig.speed_m_s : [];
  }

  function plotIds(shot) {
    const cue = shot.summary && shot.summary.cue_ball;
    const ids = [];
    if (cue && series(shot, cue).length) ids.push(cue);
    if (V.selectedBall && V.selectedBall !== cue && series(shot, V.selectedBall).length) ids.push(V.selectedBall);
    return ids;
  }

  function drawSpeedPlot(shot, f0) {
    const svg = $("speed-plot");
    const panel = $("speed-panel");
    svg.textContent = "";
    const ids = plotIds(shot);
    panel.hidden = !ids.length;
    if (!ids.length) return;
    const dur = Math.max(V.duration, 1e-3);
    let vmax = 0;
    for (const id of ids) for (const [, v] of series(shot, id)) vmax = Math.max(vmax, v);
    vmax = vmax > 0 ? Math.ceil(vmax * 1.1 * 2) / 2 : 1;
    const x = (t) => PLOT.left + (t / dur) * (PLOT.w - PLOT.left - PLOT.right);
    const y = (v) => PLOT.h - PLOT.bottom - (v / vmax) * (PLOT.h - PLOT.top - PLOT.bottom);
    svg.setAttribute("viewBox", `0 0 ${PLOT.w} ${PLOT.h}`);
    svg.appendChild(P.svgEl("path", { class: "axis",
      d: `M${PLOT.left},${PLOT.top}V${PLOT.h - PLOT.bottom}H${PLOT.w - PLOT.right}` }));
    const label = (tx, ty, text, anchor) => {
      const t = P.svgEl("text", { x: tx, y: ty, "text-anchor": anchor || "middle", class: "tick" });
      t.textContent = text;
      svg.appendChild(t);
    };
    label(PLOT.left - 4, y(vmax) + 4, vmax.toFixed(1), "end");
    label(PLOT.left - 4, y(0) + 4, "0", "end");
    label(PLOT.left, PLOT.h - 6, "0 s");
    label(PLOT.w - PLOT.right - 12, PLOT.h - 6, dur.toFixed(1) + " s");
    label(PLOT.left + 4, PLOT.top + 10, "m/s", "start");
    const names = [];
    for (const id of ids) {
      const ball = shot.balls.find((b) => b.id === id);
      const pts = series(shot, id).map(([f, v]) => x((f - f0) / shot.fps).toFixed(1) + "," + y(v).toFixed(1));
      svg.appendChild(P.svgEl("polyline", { points: pts.join(" "), class: "speed", stroke: P.css(ball ? ball.colour : ""),
                                            "data-ball": id }));
      const fig = P.ballFigures(shot, id);
      names.push(nice(id) + " (top " + Number(fig.peak_speed_m_s || 0).toFixed(2) + " m/s)");
    }
    svg.appendChild(P.svgEl("line", { class: "cursor", x1: x(0), x2: x(0), y1: PLOT.top, y2: PLOT.h - PLOT.bottom }));
    svg.setAttribute("aria-label", "Speed over time: " + names.join(", "));
    $("speed-legend").textContent = names.join(" \u00b7 ");
  }

  function moveCursor(t) {
    const c = document.querySelector("#speed-plot .cursor");
    if (!c) return;
    const dur = Math.max(V.duration, 1e-3);
    const cx = PLOT.left + (Math.max(0, Math.min(dur, t)) / dur) * (PLOT.w - PLOT.left - PLOT.right);
    c.setAttribute("x1", cx.toFixed(1));
    c.setAttribute("x2", cx.toFixed(1));
  }

  function selectBall(id) {
    V.selectedBall = V.selectedBall === id ? null : id;
    for (const tr of document.querySelectorAll("#balls tbody tr")) {
      tr.setAttribute("aria-selected", String(tr.getAttribute("data-ball") === V.selectedBall));
    }
    if (V.shot) drawSpeedPlot(V.shot, V.firstFrame);
    moveCursor(V.time);
  }

  function onShot(shot, meta, f0) {
    if (V.selectedBall && !shot.balls.some((b) => b.id === V.selectedBall)) V.selectedBall = null;
    drawTableMarks($("paths"), shot);
    fillCarom(shot);
    for (const tr of document.querySelectorAll("#balls tbody tr")) {
      tr.tabIndex = 0;
      tr.setAttribute("aria-selected", String(tr.getAttribute("data-ball") === V.selectedBall));
    }
    drawSpeedPlot(shot, f0);
  }

  function start() {
    const tbody = document.querySelector("#balls tbody");
    const pickRow = (e) => {
      const tr = e.target.closest("tr[data-ball]");
      if (tr) selectBall(tr.getAttribute("data-ball"));
    };
    tbody.addEventListener("click", pickRow);
    tbody.addEventListener("keydown", (e) => {
      if (e.key === "Enter" || e.key === " ") { e.preventDefault(); pickRow(e); }
    });
    V.hooks.shot.push(onShot);
    V.hooks.time.push((t) => moveCursor(t));
  }

  V.selectBall = selectBall;
  window.MoltInsights = { drawTableMarks, fillCarom, drawSpeedPlot, selectBall };
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
