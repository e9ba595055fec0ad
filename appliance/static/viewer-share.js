/* Sharing and keeping a shot: a share button (the Web Share sheet where the browser has one,
 * else the link copied), the QR code of the shot's link (drawn by the box: /api/shots/{id}/qr.svg),
 * the downloads (tracks.csv, the trajectory picture, shot.json), and pin / delete for whoever
 * holds the admin token (kept in this browser's localStorage, sent as a bearer token).
 * Hooks into viewer.js through window.moltViewer. */
"use strict";

(function () {
  const V = window.moltViewer;
  const $ = (id) => document.getElementById(id);
  const TOKEN_KEY = "molt.adminToken";
  let confirmTimer = null;

  function shotUrl() {
    return location.origin + "/shots/" + V.shotId;
  }

  function say(text) {
    $("share-status").textContent = text;
  }

  async function copy(text) {
    if (navigator.clipboard && window.isSecureContext) {
      await navigator.clipboard.writeText(text);
      return true;
    }
    // Plain http on the club network is not a secure context: the old way still works there.
    const box = $("share-link");
    box.hidden = false;
    box.value = text;
    box.select();
    let ok = false;
    try { ok = document.execCommand("copy"); } catch (e) { ok = false; }
    return ok;
  }

  async function share() {
    if (!V.shotId) return;
    const url = shotUrl();
    V.lastShared = url;
    if (navigator.share) {
      try {
        await navigator.share({ title: $("shot-title").textContent, url: url });
        say("Shared.");
        return;
      } catch (e) {
        if (e && e.name === "AbortError") return;  // the person closed the sheet
      }
    }
    try {
      say((await copy(url)) ? "Link copied: " + url : "Copy this link: " + url);
    } catch (e) {
      say("Copy this link: " + url);
    }
  }

  function toggleQr() {
    const box = $("qr");
    const open = box.hidden;
    box.hidden = !open;
    $("qr-toggle").setAttribute("aria-expanded", String(open));
    if (open && V.shotId) {
      const img = $("qr-img");
      img.src = "/api/shots/" + encodeURIComponent(V.shotId) + "/qr.svg";
      img.alt = "QR code of " + shotUrl();
      $("qr-caption").textContent = shotUrl();
    }
  }

  function fillDownloads(id) {
    const base = "/api/shots/" + encodeURIComponent(id) + "/";
    const set = (el, name, file) => { el.href = base + name; el.setAttribute("download", id + "-" + file); };
    set($("dl-csv"), "tracks.csv", "tracks.csv");
    set($("dl-png"), "trajectory.png", "trajectory.png");
    set($("dl-svg"), "trajectory.svg", "trajectory.svg");
    set($("dl-json"), "shot.json", "shot.json");
  }

  /* ---------- admin: pin and delete ---------- */
  function token() {
    try { return localStorage.getItem(TOKEN_KEY) || ""; } catch (e) { return ""; }
  }

  function adminSay(text) {
    $("admin-status").textContent = text;
  }

  function showAdmin() {
    const on = !!(V.status && V.status.admin_enabled) && !!V.shotId;
    $("admin").hidden = !on;
    if (!on) return;
    const have = !!token();
    $("admin-form").hidden = have;
    $("admin-actions").hidden = !have;
    $("pin").textContent = V.meta && V.meta.pinned ? "Unpin" : "Pin (keep)";
    $("pin").setAttribute("aria-pressed", String(!!(V.meta && V.meta.pinned)));
  }

  async function admin(method, path) {
    const r = await fetch(path, { method: method, headers: { Authorization: "Bearer " + token() } });
    if (r.status === 401) {
      try { localStorage.removeItem(TOKEN_KEY); } catch (e) { /* private mode */ }
      showAdmin();
      throw new Error("the box refused the admin token");
    }
    if (!r.ok) {
      let msg = "HTTP " + r.status;
      try { msg = (await r.json()).error || msg; } catch (e) { /* not JSON */ }
      throw new Error(msg);
    }
    return r.json();
  }

  async function togglePin() {
    const id = V.shotId;
    const pinned = !!(V.meta && V.meta.pinned);
    try {
      await admin("POST", "/api/admin/shots/" + encodeURIComponent(id) + (pinned ? "/unpin" : "/pin"));
      if (V.meta && V.shotId === id) V.meta.pinned = !pinned;
      const info = $("shot-info");
      const mark = " \u00b7 \u2605 pinned", busy = " \u00b7 analysing\u2026";
      let text = info.textContent.replace(mark, "");
      if (!pinned) text = text.endsWith(busy) ? text.slice(0, -busy.length) + mark + busy : text + mark;
      info.textContent = text;
      adminSay(pinned ? "Unpinned: the box may let it go when the disk fills." : "Pinned: the box keeps it.");
    } catch (e) {
      adminSay("Not done: " + e.message);
    }
    showAdmin();
  }

  async function remove() {
    const b = $("delete");
    if (!confirmTimer) {
      b.textContent = "Really delete?";
      confirmTimer = setTimeout(() => { confirmTimer = null; b.textContent = "Delete"; }, 5000);
      return;
    }
    clearTimeout(confirmTimer);
    confirmTimer = null;
    b.textContent = "Delete";
    try {
      await admin("DELETE", "/api/admin/shots/" + encodeURIComponent(V.shotId));
      adminSay("Deleted.");
      location.assign("/");
    } catch (e) {
      adminSay("Not deleted: " + e.message);
    }
  }

  function start() {
    $("share").addEventListener("click", share);
    $("qr-toggle").addEventListener("click", toggleQr);
    $("admin-form").addEventListener("submit", (e) => {
      e.preventDefault();
      const value = $("admin-token").value.trim();
      if (!value) return;
      try { localStorage.setItem(TOKEN_KEY, value); } catch (err) { adminSay("This browser keeps no token."); }
      $("admin-token").value = "";
      showAdmin();
    });
    $("admin-forget").addEventListener("click", () => {
      try { localStorage.removeItem(TOKEN_KEY); } catch (e) { /* private mode */ }
      showAdmin();
    });
    $("pin").addEventListener("click", togglePin);
    $("delete").addEventListener("click", remove);
    V.hooks.shot.push((shot, meta) => {
      $("share-panel").hidden = false;
      $("share-link").hidden = true;
      say("");
      adminSay("");
      fillDownloads(meta.id);
      if (!$("qr").hidden) { $("qr").hidden = true; toggleQr(); }
      showAdmin();
    });
    V.hooks.status.push(showAdmin);
  }

  V.share = share;
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
