/* The phone viewer: the shot's X3D in X_ITE, driven from here (play, pause, scrub, speed, top
 * and player's views), the 2D panels (viewer-panels.js), live updates over server-sent events,
 * and plain words when the camera is off or no shot has been played yet.
 *
 * The X3D (molt_core.x3d) animates each ball's Transform "ball_<id>" from a PositionInterpolator
 * "path_<id>" fed by the TimeSensor "clock". The viewer switches the clock off and sends
 * set_fraction to every node the clock was routed to, so any speed and any scrub position work.
 * window.moltViewer exposes the state for tests and for the curious. */
"use strict";

(function () {
  const P = window.MoltPanels;
  const $ = (id) => document.getElementById(id);
  const viewer = (window.moltViewer = {
    ready: false, shotId: null, revision: 0, live: true, time: 0, duration: 0, playing: false, speed: 1,
    loads: 0, errors: [], status: null, loop: false, shot: null, meta: null, firstFrame: 0,
    // extensions (viewer-controls.js, viewer-insights.js, viewer-share.js) hook in here
    hooks: { time: [], shot: [], status: [] },
    reducedMotion: !!(window.matchMedia && window.matchMedia("(prefers-reduced-motion: reduce)").matches),
  });
  function runHooks(kind, ...args) {
    for (const f of viewer.hooks[kind]) {
      try { f(...args); } catch (e) { fail("hook " + kind, e); }
    }
  }

  let browser = null;
  let scene = null;
  let driven = [];         // nodes the clock drove (set_fraction receivers)
  let ballNodes = {};      // ball id -> Transform node
  let shot = null;
  let markers = {};
  let firstFrame = 0;
  let lastTick = null;
  let scrubbing = false;
  let pendingId = null;
  let connectionLost = false;
  let noShotYet = false;
  let historyBefore = null;
  let loadSeq = 0;

  function defName(prefix, id) {
    return prefix + "_" + String(id).replace(/[^A-Za-z0-9_]/g, "_");
  }

  async function getJSON(url) {
    const r = await fetch(url, { headers: { Accept: "application/json" }, cache: "no-cache" });
    if (!r.ok) throw new Error(url + ": HTTP " + r.status);
    return r.json();
  }

  function fail(where, err) {
    const msg = where + ": " + (err && err.message ? err.message : String(err));
    viewer.errors.push(msg);
    return msg;
  }

  /* ---------- the banner: camera, no shot yet, connection, new shot ---------- */
  function updateBanner() {
    const text = $("banner-text");
    const action = $("banner-action");
    const st = viewer.status;
    let kind = "ok";
    let words;
    action.hidden = true;
    if (connectionLost) {
      kind = "bad";
      words = "Lost contact with the table's box \u2014 retrying\u2026";
    } else if (st && st.state === "starting") {
      kind = "info";
      words = "The box is starting up: shots played now are not recorded yet.";
    } else if (st && (!st.camera_connected || !st.frames_fresh)) {
      kind = "bad";
      words = "The camera is off: shots played now are not recorded.";
    } else if (noShotYet) {
      kind = "info";
      words = "No shot has been played yet. Play one: it appears here by itself.";
    } else if (pendingId) {
      kind = "info";
      words = "A new shot was played.";
      action.hidden = false;
    } else if (st && (st.state === "shot" || st.state === "processing")) {
      words = st.state === "shot" ? "Shot in progress\u2026" : "Reconstructing the shot\u2026";
    } else {
      words = viewer.live ? "Live: the newest shot shows here by itself." : "Viewing an older shot.";
      if (!viewer.live) {
        action.textContent = "Back to live";
        action.hidden = false;
      }
    }
    if (pendingId) action.textContent = "Show it";
    if (st && st.synthetic) words = "Synthetic table (a demonstration, not a camera). " + words;
    text.textContent = words;
    $("banner").className = "banner " + kind;
  }

  function applyStatus(st) {
    viewer.status = Object.assign(viewer.status || {}, st);
    updateBanner();
    runHooks("status", viewer.status);
  }

  async function pollStatus() {
    try {
      applyStatus(await getJSON("/api/status"));
      connectionLost = false;
      // Without the event stream, the status poll is how a new shot gets here.
      if (viewer.events && viewer.events.readyState !== EventSource.OPEN && viewer.ready) {
        catchUp(viewer.status.latest_shot_id);
      }
    } catch (err) {
      connectionLost = true;
      fail("status", err);
    }
    updateBanner();
  }

  /* ---------- the 3D scene ---------- */
  function named(name) {
    try {
      return scene.getNamedNode(name);
    } catch (e) {
      return null;
    }
  }

  function collectDriven(clock, ballIds) {
    const out = [];
    try {
      const routes = scene.routes;
      for (let i = 0; i < routes.length; i++) {
        const r = routes[i];
        if (r.sourceNode.getNodeName() === clock.getNodeName() && r.sourceField === "fraction_changed") {
          out.push(r.destinationNode);
        }
      }
    } catch (e) {
      fail("routes", e);
    }
    if (!out.length) {
      for (const id of ballIds) {
        const n = named(defName("path", id));
        if (n) out.push(n);
      }
    }
    return out;
  }

  async function load3D(id, seq) {
    if (!browser) return false;
    await browser.loadURL(new X3D.MFString("/api/shots/" + encodeURIComponent(id) + "/shot.x3d?rev=" + viewer.revision));
    if (seq !== loadSeq) return false;
    scene = browser.currentScene;
    const clock = named("clock");
    const ids = shot.balls.map((b) => b.id);
    ballNodes = {};
    for (const bid of ids) {
      const n = named(defName("ball", bid));
      if (n) ballNodes[bid] = n;
    }
    driven = [];
    if (clock) {
      viewer.duration = Number(clock.cycleInterval) || viewer.duration;
      clock.enabled = false; // the viewer is the clock now
      driven = collectDriven(clock, ids);
    }
    setView(viewer.view || "top");
    return true;
  }

  function setView(which) {
    viewer.view = which;
    $("view-top").setAttribute("aria-pressed", String(which === "top"));
    $("view-player").setAttribute("aria-pressed", String(which === "player"));
    if (!scene) return;
    const vp = named(which === "top" ? "view_top" : "view_player");
    if (vp) {
      vp.set_bind = true;
    } else if (browser) {
      browser.viewAll();
    }
  }

  function applyTime(t) {
    const d = viewer.duration;
    viewer.time = Math.max(0, Math.min(d, t));
    const f = d > 0 ? viewer.time / d : 0;
    for (const n of driven) {
      try {
        n.set_fraction = f;
      } catch (e) {
        fail("set_fraction", e);
      }
    }
    if (!scrubbing) $("scrub").value = String(Math.round(f * 1000));
    $("clock").textContent = viewer.time.toFixed(1) + " / " + d.toFixed(1) + " s";
    if (shot) P.moveMarkers(markers, shot, firstFrame + viewer.time * shot.fps);
    if (shot) runHooks("time", viewer.time, firstFrame + viewer.time * shot.fps);
  }

  function setPlaying(on) {
    if (on && viewer.time >= viewer.duration - 1e-6) applyTime(0);
    viewer.playing = on;
    lastTick = null;
    const b = $("play");
    b.innerHTML = on ? "&#10073;&#10073;" : "&#9654;";
    b.setAttribute("aria-label", on ? "Pause" : "Play");
  }

  function tick(now) {
    if (viewer.playing && lastTick !== null) {
      const t = viewer.time + ((now - lastTick) / 1000) * viewer.speed;
      if (t >= viewer.duration && viewer.loop && viewer.duration > 0) {
        viewer.loops = (viewer.loops || 0) + 1;
        applyTime(0);
      } else applyTime(t);
      if (t >= viewer.duration && !viewer.loop) setPlaying(false);
    }
    lastTick = viewer.playing ? now : null;
    requestAnimationFrame(tick);
  }

  viewer.seek = (t) => applyTime(t);
  viewer.setPlaying = (on) => setPlaying(on);

  /** Ball centres (X3D metres) read back from the scene: { id: [x, y, z] }. */
  viewer.positions = function () {
    const out = {};
    for (const [id, node] of Object.entries(ballNodes)) {
      const t = node.translation;
      out[id] = [t.x, t.y, t.z];
    }
    return out;
  };

  /* ---------- showing one shot ---------- */
  function shotFirstFrame(s) {
    let f = Infinity;
    for (const b of s.balls) if (b.track.length) f = Math.min(f, b.track[0].frame);
    return Number.isFinite(f) ? f : 0;
  }

  async function showShot(id, opts) {
    const seq = ++loadSeq;
    viewer.ready = false;
    setPlaying(false);
    let meta;
    try {
      // a shot stored before its analysis finished is completed in place: its files are asked
      // for by revision (they are cached as immutable under each URL)
      meta = await getJSON("/api/shots/" + id);
      shot = await getJSON("/api/shots/" + id + "/shot.json?rev=" + (meta.revision || 1));
    } catch (err) {
      stageMessage("That shot is no longer on the box.");
      fail("load " + id, err);
      return;
    }
    if (seq !== loadSeq) return;
    viewer.shotId = id;
    viewer.revision = meta.revision || 1;
    noShotYet = false;
    if (pendingId === id) pendingId = null;
    firstFrame = shotFirstFrame(shot);
    let last = firstFrame;
    for (const b of shot.balls) if (b.track.length) last = Math.max(last, b.track[b.track.length - 1].frame);
    viewer.duration = shot.fps > 0 ? (last - firstFrame) / shot.fps : 0;
    $("shot-title").textContent = "Shot of " + P.localTime(meta.created_at);
    const potted = meta.n_potted === 1 ? "1 ball potted" : meta.n_potted + " balls potted";
    $("shot-info").textContent = meta.modality + " \u00b7 " + meta.n_balls + " balls \u00b7 " + potted +
      (meta.pinned ? " \u00b7 \u2605 pinned" : "") + (meta.analysis === "partial" ? " \u00b7 analysing\u2026" : "") +
      // stored cut at the store's limit: the balls were still moving, the replay stops there
      (meta.end_reason === "max_duration" ? " \u00b7 " + P.cutText(meta) : "");
    markers = P.drawPaths($("paths"), shot);
    P.fillBalls(document.querySelector("#balls tbody"), shot, firstFrame);
    P.fillEvents($("events-panel"), $("events"), $("summary"), shot, firstFrame, (t) => applyTime(t));
    markHistory();
    try {
      if (await load3D(id, seq)) stageMessage(null);
    } catch (err) {
      stageMessage("The 3D replay could not be shown: " + fail("x3d " + id, err));
    }
    if (seq !== loadSeq) return;
    $("play").disabled = false;
    $("scrub").disabled = false;
    applyTime(0);
    Object.assign(viewer, { shot: shot, meta: meta, firstFrame: firstFrame });
    runHooks("shot", shot, meta, firstFrame);
    viewer.ready = true;
    viewer.loads += 1;
    updateBanner();
    if (opts && opts.autoplay && !viewer.reducedMotion) setPlaying(true);
  }

  function stageMessage(text) {
    const m = $("stage-message");
    m.hidden = !text;
    m.textContent = text || "";
  }

  /* ---------- history ---------- */
  function markHistory() {
    for (const li of document.querySelectorAll("#history li")) {
      li.classList.toggle("current", li.getAttribute("data-id") === viewer.shotId);
    }
  }

  function pick(id) {
    viewer.live = false;
    pendingId = null;
    history.pushState({ id: id }, "", "/shots/" + id);
    showShot(id, { autoplay: true });
  }

  async function refreshHistory(append) {
    const url = "/api/shots?limit=20" + (append && historyBefore ? "&before=" + historyBefore : "");
    try {
      const page = await getJSON(url);
      const ol = $("history");
      if (!append) ol.textContent = "";
      for (const m of page.shots) ol.appendChild(P.historyItem(m, viewer.shotId, pick));
      historyBefore = page.next_before;
      $("history-more").hidden = !historyBefore;
      if (!append && !page.shots.length) {
        ol.appendChild(Object.assign(document.createElement("li"), { className: "muted", textContent: "None yet." }));
      }
      return page.shots;
    } catch (err) {
      fail("history", err);
      return [];
    }
  }

  function goLive() {
    viewer.live = true;
    history.pushState({}, "", "/");
    const target = pendingId;
    pendingId = null;
    if (target) {
      showShot(target, { autoplay: true });
    } else {
      showNewest();
    }
  }

  async function showNewest() {
    const shots = await refreshHistory(false);
    if (shots.length) {
      await showShot(shots[0].id, { autoplay: false });
    } else {
      noShotYet = true;
      stageMessage("No shot has been played yet.");
      updateBanner();
    }
  }

  function onNewShot(meta) {
    refreshHistory(false);
    if (meta && meta.id && meta.id === viewer.shotId) {
      // the shot on screen was completed in place (its analysis finished): show that version
      if ((meta.revision || 1) > viewer.revision) showShot(meta.id, { autoplay: false });
      return;
    }
    if (!meta || !meta.id) return;
    noShotYet = false;
    if (viewer.live) {
      showShot(meta.id, { autoplay: true });
    } else {
      pendingId = meta.id;
      updateBanner();
    }
  }

  /* ---------- live events ---------- */
  // The stream is the fast path; a phone loses it (wifi, sleep, a 503 when the box has too many
  // open). The browser retries a dropped stream by itself (sending Last-Event-ID, which brings a
  // missed shot); a refused one is closed for good, so it is reopened here with backoff. Every
  // (re)open starts with a status event, and the page becoming visible asks /api/shots/latest:
  // either way a shot newer than the one on screen is shown (or offered, off live).
  let eventsBackoffMs = 1000;
  let eventsTimer = null;
  let eventsOpens = 0;
  viewer.eventsReconnects = 0;

  function catchUp(latestId) {
    if (!latestId || latestId === viewer.shotId || latestId === pendingId) return;
    onNewShot({ id: latestId });
  }

  async function checkLatest() {
    try {
      const r = await fetch("/api/shots/latest", { headers: { Accept: "application/json" }, cache: "no-cache" });
      if (r.ok) catchUp((await r.json()).id);
    } catch (err) {
      fail("latest", err);
    }
  }

  function reconnectEvents() {
    if (eventsTimer !== null) return;
    const wait = eventsBackoffMs * (0.8 + 0.4 * Math.random());
    eventsBackoffMs = Math.min(eventsBackoffMs * 2, 30000);
    eventsTimer = setTimeout(() => {
      eventsTimer = null;
      viewer.eventsReconnects += 1;
      checkLatest();
      connectEvents();
    }, wait);
  }

  function connectEvents() {
    const es = new EventSource("/api/events");
    es.addEventListener("open", () => { connectionLost = false; eventsBackoffMs = 1000; updateBanner(); });
    es.addEventListener("error", () => {
      connectionLost = es.readyState !== EventSource.OPEN;
      if (es.readyState === EventSource.CLOSED) {
        es.close();
        reconnectEvents();
      }
      updateBanner();
    });
    es.addEventListener("status", (e) => {
      const st = JSON.parse(e.data);
      applyStatus(st);
      eventsOpens += 1;
      if (eventsOpens > 1 || viewer.eventsReconnects > 0) catchUp(st.latest_shot_id);
    });
    es.addEventListener("state", (e) => applyStatus({ state: JSON.parse(e.data).state }));
    es.addEventListener("modality", (e) => applyStatus({ modality: JSON.parse(e.data).modality }));
    es.addEventListener("shot", (e) => onNewShot(JSON.parse(e.data)));
    es.addEventListener("deleted", () => refreshHistory(false));
    es.addEventListener("pinned", () => refreshHistory(false));
    viewer.events = es;
  }

  document.addEventListener("visibilitychange", () => {
    if (document.visibilityState !== "visible") return;
    checkLatest();
    if (viewer.events && viewer.events.readyState === EventSource.CLOSED) reconnectEvents();
  });

  /* ---------- start ---------- */
  function wireControls() {
    $("play").addEventListener("click", () => setPlaying(!viewer.playing));
    const scrub = $("scrub");
    scrub.addEventListener("input", () => {
      scrubbing = true;
      setPlaying(false);
      applyTime((Number(scrub.value) / 1000) * viewer.duration);
    });
    scrub.addEventListener("change", () => { scrubbing = false; });
    $("speed").addEventListener("change", (e) => { viewer.speed = Number(e.target.value) || 1; });
    $("view-top").addEventListener("click", () => setView("top"));
    $("view-player").addEventListener("click", () => setView("player"));
    $("banner-action").addEventListener("click", goLive);
    $("history-more").addEventListener("click", () => refreshHistory(true));
    window.addEventListener("popstate", () => route());
    document.addEventListener("keydown", (e) => {
      if (e.key === " " && e.target === document.body) {
        e.preventDefault();
        if (!$("play").disabled) setPlaying(!viewer.playing);
      }
    });
  }

  function route() {
    const m = /^\/shots\/([0-9]{8}-[0-9]{6}-[0-9]{3}(?:-[0-9]{1,4})?)$/.exec(location.pathname);
    if (m) {
      viewer.live = false;
      refreshHistory(false);
      showShot(m[1], { autoplay: false });
    } else {
      viewer.live = true;
      showNewest();
    }
  }

  async function start() {
    wireControls();
    if (typeof window.X3D === "function") {
      try {
        await X3D();
        browser = X3D.getBrowser("#scene");
        browser.setBrowserOption("Timings", false);
      } catch (err) {
        browser = null;
        stageMessage("The 3D viewer could not start: " + fail("x_ite", err));
      }
    } else {
      stageMessage("The 3D viewer (X_ITE) is not installed on the box: run `make viewer` there.");
      fail("x_ite", "X_ITE script missing");
    }
    requestAnimationFrame(tick);
    await pollStatus();
    setInterval(pollStatus, 10000);
    connectEvents();
    route();
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
