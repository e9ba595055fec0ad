"""Exports round-trip against a real shot (simulated, tracked by the real pipeline, saved by the
box's save_shot): tracks.csv row for row, the molt-shot/1 JSON Schema, the pockets and radii in
the shot file, the trajectory picture (SVG parsed, PNG decoded), all served by a real uvicorn."""
import csv
import io
import json
import time
import xml.etree.ElementTree as ET

import cv2
import httpx
import jsonschema
import numpy as np
import pytest

from appliance.config import parse_config
from appliance.exports.picture import POCKET_RGB, trajectory_png, trajectory_svg
from appliance.exports.tracks_csv import COLUMNS, tracks_csv
from appliance.http import ServerThread, create_app
from appliance.http.exports import SCHEMA_PATH
from appliance.state import EventBus, Status
from appliance.store import ShotStore
from appliance.store.record import ShotMeta, save_shot
from molt_core.shot import shot_from_dict
from molt_core.table import DISPLAY_RGB, modality_preset
from tests.helpers.shotfactory import standard_shot

SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """(store, shot id, shot.json dict as stored, modality) for the standard snooker shot."""
    d, _, _, source = standard_shot(1)
    assert source == "pipeline"
    mod = modality_preset("snooker")
    store = ShotStore(tmp_path_factory.mktemp("exports"), min_free_bytes=0)
    shot = shot_from_dict(d)
    now = time.time()
    sid = save_shot(store, shot, mod, ShotMeta(0, shot.n_frames - 1, now - 2.0, now, source="synth:snooker?seed=1"))
    record = json.loads(store.file_path(sid, "shot.json").read_text())
    yield store, sid, record, mod
    store.close()


def test_shot_file_carries_ball_radius_mm_and_the_pockets(saved):
    _, _, record, mod = saved
    assert {b["id"]: b["radius_mm"] for b in record["balls"]} == {b["id"]: 25.5 for b in record["balls"]}
    pockets = record["baize"]["pockets"]
    assert [(p["kind"], p["x_mm"], p["y_mm"], p["radius_mm"]) for p in pockets] == [
        (p.kind, p.centre_mm[0], p.centre_mm[1], p.radius_mm) for p in mod.table.pockets()]
    assert len(pockets) == 6 and pockets[1]["x_mm"] == 1854.0


def test_real_shot_validates_against_the_schema_and_a_broken_one_does_not(saved):
    _, _, record, _ = saved
    schema = json.loads(SCHEMA_PATH.read_text())
    validator = jsonschema.Draft202012Validator(schema)
    jsonschema.Draft202012Validator.check_schema(schema)
    validator.validate(record)
    assert record.get("events") and record.get("summary"), "the real shot should have events and a summary"
    broken = json.loads(json.dumps(record))
    del broken["balls"][0]["track"][0]["state"]
    broken["baize"]["pockets"][0]["kind"] = "middle"
    errors = sorted(".".join(str(p) for p in e.absolute_path) for e in validator.iter_errors(broken))
    assert errors == ["baize.pockets.0.kind", "balls.0.track.0"], errors


def test_tracks_csv_is_every_sample_of_every_ball(saved):
    _, _, record, _ = saved
    text = tracks_csv(record)
    rows = list(csv.DictReader(io.StringIO(text)))
    assert tuple(rows[0].keys()) == COLUMNS
    assert len(rows) == sum(len(b["track"]) for b in record["balls"])
    by_key = {(r["ball"], int(r["frame"])): r for r in rows}
    uncertain = record["quality"]["uncertain_frames"]
    assert any(uncertain.values()), "the real shot has uncertain frames to mark"
    for b in record["balls"]:
        for p in b["track"]:
            r = by_key[(b["id"], p["frame"])]
            assert r["colour"] == b["colour"] and r["state"] == p["state"]
            assert [float(r[k]) for k in ("x_px", "y_px", "x_mm", "y_mm", "z_mm")] == \
                   [p[k] for k in ("x_px", "y_px", "x_mm", "y_mm", "z_mm")]
            assert float(r["t_s"]) == pytest.approx(p["frame"] / record["fps"], abs=1e-4)
            assert r["uncertain"] == ("1" if p["frame"] in uncertain.get(b["id"], []) else "0")
    frames = [int(r["frame"]) for r in rows]
    assert frames == sorted(frames)


def test_trajectory_svg_draws_pockets_paths_and_events(saved):
    _, _, record, _ = saved
    root = ET.fromstring(trajectory_svg(record).encode())
    assert root.get("viewBox") == "-60 -60 1974 1055"
    groups = {g.get("class"): g for g in root.iter(SVG + "g") if g.get("class") in ("pockets", "paths", "events")}
    assert len(list(groups["pockets"])) == 6
    drawn = {g.get("data-ball") for g in groups["paths"]}
    assert drawn == {b["id"] for b in record["balls"] if any(p["state"] == "on_table" for p in b["track"])}
    shown = [e for e in record["events"] if e["type"] != "rest" and e.get("x_mm") is not None]
    assert len(list(groups["events"])) == len(shown) > 0
    kinds = {g.get("class").split()[1] for g in groups["events"]}
    assert kinds == {e["type"] for e in shown}


def test_trajectory_png_shows_the_pockets_dark_and_the_paths_in_colour(saved):
    _, _, record, _ = saved
    img = cv2.imdecode(np.frombuffer(trajectory_png(record, 987), np.uint8), cv2.IMREAD_COLOR)
    scale = 987 / (1854 + 120)
    assert img.shape == (int(round((935 + 120) * scale)), 987, 3)
    for p in record["baize"]["pockets"]:
        # half-way between the pocket's centre and its edge, away from the cloth: the hole, dark
        x = (p["x_mm"] + 60 + (p["x_mm"] - 927) / 927 * p["radius_mm"] * 0.5) * scale
        y = (p["y_mm"] + 60 + (p["y_mm"] - 467.5) / 467.5 * p["radius_mm"] * 0.5) * scale
        assert np.abs(img[int(y), int(x)].astype(int) - [round(255 * c) for c in reversed(POCKET_RGB)]).max() <= 3
    # every ball at rest on the table, away from the event markers: its colour's disc at its last place
    marks = [(e["x_mm"], e["y_mm"]) for e in record["events"] if e.get("x_mm") is not None]
    checked = 0
    for b in record["balls"]:
        last = b["track"][-1]
        if last["state"] != "on_table" or any(np.hypot(last["x_mm"] - x, last["y_mm"] - y) < 40 for x, y in marks):
            continue
        want = [round(255 * c) for c in reversed(DISPLAY_RGB[b["colour"]])]
        got = img[int(round((last["y_mm"] + 60) * scale)), int(round((last["x_mm"] + 60) * scale))].astype(int)
        assert np.abs(got - want).max() <= 3, (b["id"], got, want)
        checked += 1
    assert checked >= 5


@pytest.fixture(scope="module")
def served(saved):
    store, sid, record, _ = saved
    status = Status(EventBus(), camera_connected=True, last_frame_monotonic=time.monotonic(), modality="snooker")
    server = ServerThread(create_app(store, status, parse_config({}, "<test>"))).start()
    yield server.url, sid, record
    server.stop()


def test_the_api_serves_every_export(served):
    url, sid, record = served
    with httpx.Client(base_url=url, timeout=30) as c:
        r = c.get(f"/api/shots/{sid}/tracks.csv")
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
        assert r.text == tracks_csv(record)
        r2 = c.get(f"/api/shots/{sid}/tracks.csv", headers={"If-None-Match": r.headers["etag"]})
        assert r2.status_code == 304
        png = c.get(f"/api/shots/{sid}/trajectory.png", params={"width_px": 400})
        assert png.status_code == 200 and png.headers["content-type"] == "image/png"
        assert cv2.imdecode(np.frombuffer(png.content, np.uint8), cv2.IMREAD_COLOR).shape[1] == 400
        assert c.get(f"/api/shots/{sid}/trajectory.png", params={"width_px": 10}).status_code == 422
        svg = c.get(f"/api/shots/{sid}/trajectory.svg")
        assert svg.status_code == 200 and svg.headers["content-type"].startswith("image/svg+xml")
        assert ET.fromstring(svg.content).tag == SVG + "svg"
        missing = c.get("/api/shots/20000101-000000-000/tracks.csv")
        assert missing.status_code == 404 and "no shot with id" in missing.json()["error"]
        schema = c.get("/api/schema/molt-shot-1.json")
        assert schema.status_code == 200 and schema.json() == json.loads(SCHEMA_PATH.read_text())
        jsonschema.validate(c.get(f"/api/shots/{sid}/shot.json").json(), schema.json())
        links = c.get(f"/api/shots/{sid}").json()["links"]
        assert c.get(links["tracks_csv"]).status_code == 200 and c.get(links["trajectory_svg"]).status_code == 200
