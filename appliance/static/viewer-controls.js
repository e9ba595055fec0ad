/* The replay controls beyond play and scrub: a frame back and forward (buttons and the , and .
 * keys), loop, fullscreen for the 3D stage, trails on the 2D view (the last second of each
 * ball's path behind it), the scrubber's aria-valuetext ("1.2 of 4.5 s, frame 24"), and respect
 * for prefers-reduced-motion (no autoplay: viewer.js; no smooth scrolling or transitions: CSS).
 * Hooks into viewer.js through window.moltViewer. */
"use strict";

(function () {
  const P = window.MoltPanels;
  const V = window.moltViewer;
  const $ = (id) => document.getElementById(id);
  const TRAIL_S = 1.0;
  V.trails = false;

  function frameOf(t) {
    return V.shot ? Math.round(V.firstFrame + t * V.shot.fps) : 0;
  }

  /** Step by n frames (pauses the replay); the time lands on a frame exactly. */
  function step(n) {
    if (!V.shot || !(V.shot.fps > 0)) return;
    V.setPlaying(false);
    const f = Math.round(V.time * V.shot.fps) + n;
    V.seek(Math.max(0, Math.min(V.duration, f / V.shot.fps)));
  }

  function setLoop(on) {
    V.loop = !!on;
    $("loop").setAttribute("aria-pressed", String(V.loop));
  }

  function setTrails(on) {
    V.trails = !!on;
    $("trails").setAttribute("aria-pressed", String(V.trails));
    $("paths").classList.toggle("trails-on", V.trails);
    drawTrails(V.time);
  }

  function drawTrails(t) {
    const svg = $("paths");
    let g = svg.querySelector("g.trails");
    if (!V.trails || !V.shot) {
      if (g) g.remove();
      return;
    }
    if (!g) {
      g = P.svgEl("g", { class: "trails" });
      const firstBall = svg.querySelector("circle.ball");
      if (firstBall) svg.insertBefore(g, firstBall);
      else svg.appendChild(g);
    }
    const shot = V.shot;
    const now = V.firstFrame + t * shot.fps;
    const from = now - TRAIL_S * shot.fps;
    g.textContent = "";
    for (const ball of shot.balls) {
      const pts = [];
      for (const p of ball.track) {
        if (p.frame < from || p.frame > now || p.state === "potted") continue;
        pts.push(p.x_mm.toFixed(1) + "," + p.y_mm.toFixed(1));
      }
      const here = P.positionAt(ball, now);
      if (here && here.state !== "potted") pts.push(here.x_mm.toFixed(1) + "," + here.y_mm.toFixed(1));
      if (pts.length > 1) {
        g.appendChild(P.svgEl("polyline", { points: pts.join(" "), class: "trail", stroke: P.css(ball.colour),
                                            "data-ball": ball.id }));
      }
    }
  }

  function describeTime(t) {
    const d = V.duration;
    $("scrub").setAttribute("aria-valuetext", t.toFixed(1) + " of " + d.toFixed(1) + " s, frame " + frameOf(t));
  }

  function fullscreen() {
    const stage = $("stage");
    if (document.fullscreenElement) {
      document.exitFullscreen();
    } else if (stage.requestFullscreen) {
      stage.requestFullscreen().catch((e) => V.errors.push("fullscreen: " + e.message));
    }
  }

  function start() {
    $("frame-back").addEventListener("click", () => step(-1));
    $("frame-fwd").addEventListener("click", () => step(1));
    $("loop").addEventListener("click", () => setLoop(!V.loop));
    $("trails").addEventListener("click", () => setTrails(!V.trails));
    const fs = $("fullscreen");
    fs.hidden = !document.fullscreenEnabled;
    fs.addEventListener("click", fullscreen);
    document.addEventListener("fullscreenchange", () => {
      fs.setAttribute("aria-pressed", String(!!document.fullscreenElement));
    });
    document.addEventListener("keydown", (e) => {
      if (e.target !== document.body || $("play").disabled) return;
      if (e.key === ",") { e.preventDefault(); step(-1); }
      else if (e.key === ".") { e.preventDefault(); step(1); }
    });
    V.hooks.time.push((t) => { describeTime(t); drawTrails(t); });
    V.hooks.shot.push(() => {
      for (const id of ["frame-back", "frame-fwd"]) $(id).disabled = false;
      drawTrails(V.time);
    });
    if (V.reducedMotion) document.documentElement.classList.add("reduced-motion");
  }

  V.step = step;
  V.setLoop = setLoop;
  V.setTrails = setTrails;
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
