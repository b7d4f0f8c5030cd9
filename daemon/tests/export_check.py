#!/usr/bin/env python3
"""Independent checks of `podctl export` files against the recording they came from.

The recording is read with the `mcap` package (not podd's reader); positions go through pyproj
(EPSG:4978 ECEF <-> EPSG:4979 WGS 84 3-D, EPSG:326zz/327zz UTM); rotations are rebuilt with
numpy from the recorded `/eo` quaternion (optical frame x right, y down, z line of sight ->
ECEF) and compared with the matrices each tool builds from the exported angles:

* odm: OpenDroneMap `opendm/photo.py` `compute_opk` — `cnb = Rz(yaw)·Ry(pitch)·Rx(roll)`
  (Bäumker) and `cbb` (image x/y swapped, z flipped) — must equal NED_from_body, then ODM's
  ω/φ/κ through OpenSfM's `rotation_from_opk` must give the recorded camera rotation;
* applanix / metashape: Rx(ω)·Ry(φ)·Rz(κ) = map_from_photo in the UTM grid / local ENU frame;
* geojson / kml: footprint corners projected back into the camera land on the sensor corners,
  ellipses are consistent with the recorded target σ's.

Usage: export_check.py KIND RECORDING FILE [ARGS...]; prints a JSON summary, exits non-zero on
the first failed check (an AssertionError naming it).
"""
import glob
import json
import math
import os
import sys
import tomllib
import xml.etree.ElementTree as ET

import numpy as np
from mcap.reader import make_reader
from pyproj import CRS, Transformer

WEEK_NS = 604_800 * 10**9
TO_GEO = Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)
TO_ECEF = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
# Photogrammetric photo frame (x right, y up, z back) from the optical frame (x right, y down, z
# line of sight).
PHOTO_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0])


def read_recording(path):
    files = sorted(glob.glob(os.path.join(path, "*.mcap"))) if os.path.isdir(path) else [path]
    eos, targets, meta = [], [], {}
    for f in files:
        with open(f, "rb") as fh:
            r = make_reader(fh)
            for m in r.iter_metadata():
                if m.name == "podd.config":
                    meta.update(m.metadata)
        with open(f, "rb") as fh:
            for _, channel, msg in make_reader(fh).iter_messages(topics=["/eo", "/target"]):
                (eos if channel.topic == "/eo" else targets).append(json.loads(msg.data))
    return eos, targets, meta


def rot_q(q):
    w, x, y, z = np.array(q) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def enu_from_ecef(lat_deg, lon_deg):
    la, lo = math.radians(lat_deg), math.radians(lon_deg)
    e = [-math.sin(lo), math.cos(lo), 0.0]
    n = [-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)]
    u = [math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)]
    return np.array([e, n, u])


NED_FROM_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def geo(ecef):
    lon, lat, h = TO_GEO.transform(*ecef)
    return lon, lat, h


def good_eos(eos):
    return [e for e in eos if not e["flags"]["degraded"]]


def name(e):
    return f"frame_{e['exposure']['frame']:06d}.jpg"


def wrap_deg(d):
    return (d + 180.0) % 360.0 - 180.0


def check_odm(rec, path, max_rate_deg_s):
    eos, _, _ = read_recording(rec)
    good = good_eos(eos)
    lines = open(path).read().strip().split("\n")
    assert lines[0] == "EPSG:4326", lines[0]
    rows = [l.split() for l in lines[1:]]
    assert len(rows) == len(good), (len(rows), len(good))
    # opendm/photo.py compute_opk: cbb maps the image frame (x right, y up, z back) to the body.
    cbb = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    worst_matrix = worst_opk = max_rate = 0.0
    prev = None
    for row, e in zip(rows, good):
        assert row[0] == name(e), (row[0], name(e))
        lon, lat, h = geo(e["camera_ecef_m"])
        assert abs(float(row[1]) - lon) < 2e-9 and abs(float(row[2]) - lat) < 2e-9, row
        assert abs(float(row[3]) - h) < 1e-3, (row[3], h)
        y, p, r = (math.radians(float(v)) for v in row[4:7])
        # ODM's cnb (Bäumker's YPR matrix), written as in compute_opk.
        cy, sy, cp, sp, cr, sr = math.cos(y), math.sin(y), math.cos(p), math.sin(p), math.cos(r), math.sin(r)
        cnb = np.array([
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ])
        ecef_from_optical = rot_q(e["ecef_from_cam_wxyz"])
        enu_from_optical = enu_from_ecef(lat, lon) @ ecef_from_optical
        # body = cbb · photo = cbb · PHOTO_FROM_OPTICAL · optical.
        ned_from_body = NED_FROM_ENU @ enu_from_optical @ (cbb @ PHOTO_FROM_OPTICAL).T
        worst_matrix = max(worst_matrix, float(np.abs(cnb - ned_from_body).max()))
        # ODM's ω/φ/κ with its intended local frame (north, east, down -> ENU), then OpenSfM's
        # rotation_from_opk (world ENU -> OpenCV camera) must give the recorded rotation.
        cen = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
        ceb = cen @ cnb @ cbb
        om = math.atan2(-ceb[1][2], ceb[2][2])
        ph = math.asin(ceb[0][2])
        ka = math.atan2(-ceb[0][1], ceb[0][0])
        rc = np.diag([1.0, -1.0, -1.0])
        cam_from_world = rc @ rz(-ka) @ ry(-ph) @ rx(-om)
        worst_opk = max(worst_opk, float(np.abs(cam_from_world.T - enu_from_optical).max()))
        t = e["exposure"]["mid_gps_ns"] * 1e-9
        ypr = [float(v) for v in row[4:7]]
        if prev is not None:
            dt = t - prev[0]
            for a, b in zip(ypr, prev[1]):
                max_rate = max(max_rate, abs(wrap_deg(a - b)) / dt)
        prev = (t, ypr)
    # 6 decimals of a degree = 1.7e-8 rad per angle.
    assert worst_matrix < 1e-6, f"ODM cnb vs recorded rotation: {worst_matrix}"
    assert worst_opk < 1e-6, f"ODM opk -> OpenSfM rotation vs recorded: {worst_opk}"
    assert max_rate < max_rate_deg_s, f"angles not steady: {max_rate} deg/s"
    yaws = [float(r[4]) for r in rows]
    pitches = [float(r[5]) for r in rows]
    rolls = [float(r[6]) for r in rows]
    return {
        "rows": len(rows),
        "max_matrix_diff": worst_matrix,
        "max_opensfm_diff": worst_opk,
        "max_angle_rate_deg_s": max_rate,
        "yaw_range_deg": [min(yaws), max(yaws)],
        "pitch_range_deg": [min(pitches), max(pitches)],
        "roll_range_deg": [min(rolls), max(rolls)],
    }


def opk_matrix(o, p, k):
    return rx(math.radians(o)) @ ry(math.radians(p)) @ rz(math.radians(k))


def check_applanix(rec, path):
    eos, _, _ = read_recording(rec)
    good = good_eos(eos)
    lines = open(path).read().split("\n")
    i_units = lines.index("(position in Meters, orientation in Degrees, lat, long in Deg)")
    header, cols = lines[:i_units], lines[i_units + 1].split("\t")
    assert cols == ["ID", "# EVENT", "TIME(s)", "EASTING", "NORTHING", "ELLIPSOID HEIGHT",
                    "OMEGA", "PHI", "KAPPA", "LAT", "LONG"], cols
    # Expected zone from the first exposure (UTM: 6° zones from 180°W).
    lon0, lat0, _ = geo(good[0]["camera_ecef_m"])
    zone = int((lon0 + 180.0) // 6.0) + 1
    hemi = "North" if lat0 >= 0 else "South"
    epsg = (32600 if lat0 >= 0 else 32700) + zone
    params = {p.name: p.value for p in CRS.from_epsg(epsg).coordinate_operation.params}
    grid = [l.strip() for l in header if l.strip().startswith("Grid:")]
    assert len(grid) == 1, header
    fields = dict(part.split(":", 1) for part in grid[0].split(";"))
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    assert fields["Zone"].startswith(f"UTM {hemi} {zone} "), fields
    assert fields["Datum"] == "WGS84", fields
    datum = [l for l in header if l.strip().startswith("Mapping frame datum:")]
    assert datum and "WGS84" in datum[0] and "UTM" in datum[0], datum
    cm = [l for l in header if l.strip().startswith("central meridian")][0]
    assert abs(float(cm.split("=")[1].split()[0]) - params["Longitude of natural origin"]) < 1e-9
    sf = [l for l in header if "grid scale factor" in l][0]
    assert abs(float(sf.split("grid scale factor =")[1].strip(" :")) - params["Scale factor at natural origin"]) < 1e-9
    fe = [l for l in header if l.strip().startswith("false easting")][0]
    assert abs(float(fe.split("=")[1].split()[0]) - params["False easting"]) < 1e-6
    assert abs(float(fe.split("false northing =")[1].split()[0]) - params["False northing"]) < 1e-6
    week_line = [l for l in header if l.strip().startswith("GPS week:")]
    assert len(week_line) == 1, header
    week = int(week_line[0].split(":")[1].split()[0])
    assert week == good[0]["exposure"]["mid_gps_ns"] // WEEK_NS, (week, good[0]["exposure"])
    to_utm = Transformer.from_crs("EPSG:4979", f"EPSG:{epsg}", always_xy=True)
    rows = [l.split("\t") for l in lines[i_units + 2:] if l.strip()]
    assert len(rows) == len(good)
    worst = 0.0
    for row, e in zip(rows, good):
        assert row[0] == name(e) and row[1] == str(e["exposure"]["frame"])
        t_s = (e["exposure"]["mid_gps_ns"] - week * WEEK_NS) / 1e9
        assert abs(float(row[2]) - t_s) < 1e-6, (row[2], t_s)
        lon, lat, h = geo(e["camera_ecef_m"])
        east, north = to_utm.transform(lon, lat)
        assert abs(float(row[3]) - east) < 2e-3 and abs(float(row[4]) - north) < 2e-3, (row, east, north)
        assert abs(float(row[5]) - h) < 1e-3
        # Grid axes at the camera, from pyproj: grid coordinates of true north and east.
        d = 1e-6
        e0 = np.array(to_utm.transform(lon, lat))
        north_g = np.array(to_utm.transform(lon, lat + d)) - e0
        east_g = np.array(to_utm.transform(lon + d, lat)) - e0
        grid_from_enu = np.eye(3)
        grid_from_enu[:2, 0] = east_g / np.linalg.norm(east_g)
        grid_from_enu[:2, 1] = north_g / np.linalg.norm(north_g)
        r = grid_from_enu @ enu_from_ecef(lat, lon) @ rot_q(e["ecef_from_cam_wxyz"]) @ PHOTO_FROM_OPTICAL
        worst = max(worst, float(np.abs(opk_matrix(*map(float, row[6:9])) - r).max()))
    # The grid axes from finite differences are orthogonal to ~1e-6 (scale varies with azimuth
    # by < 1e-9 over 0.1 m, but the TM mapping is conformal so the angle is exact to ~1e-7).
    assert worst < 1e-5, f"Applanix OPK vs recorded rotation: {worst}"
    return {"rows": len(rows), "zone": f"{zone}{hemi[0]}", "epsg": epsg, "gps_week": week,
            "max_matrix_diff": worst}


def check_metashape(rec, path):
    eos, _, _ = read_recording(rec)
    good = good_eos(eos)
    lines = [l for l in open(path).read().split("\n") if l.strip()]
    comments = [l for l in lines if l.startswith("#")]
    body = [l for l in lines if not l.startswith("#")]
    text = "\n".join(comments)
    assert "EPSG::4326" in text and "Omega, Phi, Kappa" in text, comments
    assert comments[-1] == "#Label,X/Longitude,Y/Latitude,Z/Altitude,Omega,Phi,Kappa,X_accuracy,Y_accuracy,Z_accuracy"
    assert 'columns="nxyzabcXYZ"' in text
    assert len(body) == len(good)
    worst = 0.0
    for l, e in zip(body, good):
        row = l.split(",")
        assert row[0] == name(e)
        lon, lat, h = geo(e["camera_ecef_m"])
        assert abs(float(row[1]) - lon) < 2e-9 and abs(float(row[2]) - lat) < 2e-9
        assert abs(float(row[3]) - h) < 1e-3
        r = enu_from_ecef(lat, lon) @ rot_q(e["ecef_from_cam_wxyz"]) @ PHOTO_FROM_OPTICAL
        worst = max(worst, float(np.abs(opk_matrix(*map(float, row[4:7])) - r).max()))
        c = e["covariance"]
        for got, var in [(row[7], c[1][1]), (row[8], c[0][0]), (row[9], c[2][2])]:
            assert abs(float(got) - math.sqrt(var)) < 6e-4, (got, var)
    assert worst < 1e-6, worst
    return {"rows": len(body), "max_matrix_diff": worst}


def camera(meta):
    cfg = tomllib.loads(meta["config.toml"])
    cam, tgt = cfg["camera"], cfg["target"]
    f = cam["focal_length_mm"] * 1000.0 / cam["pixel_pitch_um"]
    w, h = cam["image_width_px"], cam["image_height_px"]
    off = cam.get("principal_point_offset_px", [0.0, 0.0])
    cx, cy = (w - 1) / 2 + off[0], (h - 1) / 2 + off[1]
    d = cam.get("distortion", {})
    k1, k2, k3, p1, p2 = (d.get(k, 0.0) for k in ["k1", "k2", "k3", "p1", "p2"])

    def project(p_cam):
        x, y = p_cam[0] / p_cam[2], p_cam[1] / p_cam[2]
        r2 = x * x + y * y
        rad = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
        xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return cx + f * xd, cy + f * yd

    corners = [(-0.5, -0.5), (w - 0.5, -0.5), (w - 0.5, h - 0.5), (-0.5, h - 0.5)]
    return project, corners, tgt["height_m"]


def ring_ok(ring):
    from shapely.geometry import LinearRing, Polygon
    assert ring[0] == ring[-1], "ring not closed"
    lr = LinearRing([(p[0], p[1]) for p in ring])
    assert lr.is_ccw, "exterior ring not counter-clockwise (RFC 7946 §3.1.6)"
    poly = Polygon(lr)
    assert poly.is_valid, "invalid polygon"
    return poly


def check_footprint(ring, e, project, corners, height_m):
    """Each footprint vertex is on the surface and projects onto a sensor corner."""
    c = np.array(e["camera_ecef_m"])
    cam_from_ecef = rot_q(e["ecef_from_cam_wxyz"]).T
    pix = []
    for p in ring[:-1]:
        assert abs(p[2] - height_m) < 2e-3, (p, height_m)
        x = np.array(TO_ECEF.transform(*p))
        pix.append(project(cam_from_ecef @ (x - c)))
    # Corners in image order, possibly reversed to make the ring counter-clockwise.
    best = min(
        max(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(order, pix))
        for order in [corners, corners[::-1], *[corners[i:] + corners[:i] for i in range(1, 4)],
                      *[(corners[::-1])[i:] + (corners[::-1])[:i] for i in range(1, 4)]]
    )
    return best


def ellipse_check(ring, props, target):
    """Vertices lie on the stated ellipse; its N/E variances equal the recorded σ²."""
    k2 = 5.991464547107979
    a, b, th = props["semi_major_m"], props["semi_minor_m"], math.radians(props["major_bearing_deg"])
    u = np.array([math.cos(th), math.sin(th)])  # (north, east) of the major axis
    v = np.array([-math.sin(th), math.cos(th)])
    c = np.array(target["ecef_m"])
    enu = enu_from_ecef(target["lat"], target["lon"])
    worst = 0.0
    for p in ring[:-1]:
        d = enu @ (np.array(TO_ECEF.transform(*p)) - c)
        ne = np.array([d[1], d[0]])
        worst = max(worst, abs((ne @ u) ** 2 / a ** 2 + (ne @ v) ** 2 / b ** 2 - 1.0))
    # Vertices are rounded to 1e-9° (≤ 0.12 mm), which moves the ellipse equation by up to
    # 2·0.12 mm / b: return the residual in units of that.
    worst /= 2 * 1.2e-4 / b
    var_n = (a * a * math.cos(th) ** 2 + b * b * math.sin(th) ** 2) / k2
    var_e = (a * a * math.sin(th) ** 2 + b * b * math.cos(th) ** 2) / k2
    sn, se = target["sigma_neu_m"][0], target["sigma_neu_m"][1]
    assert abs(math.sqrt(var_n) - sn) < 1e-6 + 1e-4 * sn, (var_n, sn)
    assert abs(math.sqrt(var_e) - se) < 1e-6 + 1e-4 * se, (var_e, se)
    return worst


def check_geojson(rec, path):
    from shapely.geometry import Point, shape
    eos, targets, meta = read_recording(rec)
    good = good_eos(eos)
    project, corners, height_m = camera(meta)
    fc = json.load(open(path))
    assert fc["type"] == "FeatureCollection" and set(fc) <= {"type", "features", "bbox"}
    kinds = {}
    for f in fc["features"]:
        assert f["type"] == "Feature" and isinstance(f["properties"], dict), f
        assert f["geometry"]["type"] in ("Point", "Polygon")
        kinds.setdefault(f["properties"]["kind"], []).append(f)
    assert len(kinds["exposure"]) == len(good)
    assert len(kinds["footprint"]) == len(good), "every nadir exposure sees the ground"
    assert len(kinds.get("target", [])) == len(targets) > 0
    assert len(kinds.get("target_ellipse", [])) == len(targets)
    by_frame = {e["exposure"]["frame"]: e for e in good}
    for f in kinds["exposure"]:
        p = f["properties"]
        e = by_frame[p["frame"]]
        lon, lat, h = geo(e["camera_ecef_m"])
        x = f["geometry"]["coordinates"]
        assert len(x) == 3 and abs(x[0] - lon) < 2e-9 and abs(x[1] - lat) < 2e-9 and abs(x[2] - h) < 1e-3, (x, lon, lat)
        assert p["mid_gps_ns"] == e["exposure"]["mid_gps_ns"]
        assert p["gps_week"] == e["exposure"]["mid_gps_ns"] // WEEK_NS
        assert abs(p["sigma_north_m"] - math.sqrt(e["covariance"][0][0])) < 1e-9
        assert p["image"] == name(e)
    worst_px = 0.0
    for f in kinds["footprint"]:
        e = by_frame[f["properties"]["frame"]]
        ring = f["geometry"]["coordinates"][0]
        assert len(f["geometry"]["coordinates"]) == 1 and len(ring) == 5
        poly = ring_ok(ring)
        lon, lat, _ = geo(e["camera_ecef_m"])
        assert shape(f["geometry"]).contains(Point(lon, lat)), "nadir camera above its footprint"
        assert poly.area > 0
        worst_px = max(worst_px, check_footprint(ring, e, project, corners, height_m))
    # 9 decimals of a degree ≈ 0.1 mm on the ground, ~0.01 px at 40 m with f ≈ 3090 px.
    assert worst_px < 0.05, f"footprint corners off the sensor corners by {worst_px} px"
    worst_el = 0.0
    full = 0
    for f, t in zip(kinds["target"], targets):
        x = f["geometry"]["coordinates"]
        assert abs(x[0] - t["lon"]) < 2e-9 and abs(x[1] - t["lat"]) < 2e-9 and abs(x[2] - t["altHAE"]) < 1e-3
        assert f["properties"]["frame"] == t["frame"]
    for f, t in zip(kinds["target_ellipse"], targets):
        p = f["properties"]
        assert p["confidence"] == 0.95 and p["frame"] == t["frame"]
        ring = f["geometry"]["coordinates"][0]
        assert len(ring) == 73
        ring_ok(ring)
        assert shape(f["geometry"]).contains(Point(t["lon"], t["lat"]))
        worst_el = max(worst_el, ellipse_check(ring, p, t))
        full += p["covariance"] == "full"
    assert worst_el < 1.0, f"ellipse vertices off the ellipse by {worst_el} × the rounding"
    assert full == len(targets), "every target's covariance re-computed from its EO"
    return {"exposures": len(good), "footprints": len(kinds["footprint"]), "targets": len(targets),
            "max_corner_px": worst_px, "max_ellipse_residual_of_rounding": worst_el,
            "semi_major_m": [min(f["properties"]["semi_major_m"] for f in kinds["target_ellipse"]),
                             max(f["properties"]["semi_major_m"] for f in kinds["target_ellipse"])]}


def check_kml(rec, path):
    eos, targets, meta = read_recording(rec)
    good = good_eos(eos)
    project, corners, height_m = camera(meta)
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.parse(path).getroot()
    assert root.tag == "{http://www.opengis.net/kml/2.2}kml", root.tag
    doc = root.find("k:Document", ns)
    folders = {f.find("k:name", ns).text: f for f in doc.findall("k:Folder", ns)}
    assert set(folders) == {"Exposures", "Footprints", "Targets"}, set(folders)

    def coords(el):
        return [tuple(float(v) for v in c.split(",")) for c in el.text.split()]

    def data(pm):
        return {d.get("name"): d.find("k:value", ns).text for d in pm.find("k:ExtendedData", ns)}

    exp = folders["Exposures"].findall("k:Placemark", ns)
    assert len(exp) == len(good)
    for pm, e in zip(exp, good):
        assert pm.find("k:name", ns).text == name(e)
        pt = pm.find("k:Point", ns)
        assert pt.find("k:altitudeMode", ns).text == "clampToGround"
        (x,) = coords(pt.find("k:coordinates", ns))
        lon, lat, h = geo(e["camera_ecef_m"])
        assert abs(x[0] - lon) < 2e-9 and abs(x[1] - lat) < 2e-9, (x, lon, lat)
        d = data(pm)
        assert int(d["mid_gps_ns"]) == e["exposure"]["mid_gps_ns"]
        assert abs(float(d["height_ellipsoid_m"]) - h) < 1e-3
    fps = folders["Footprints"].findall("k:Placemark", ns)
    assert len(fps) == len(good)
    worst_px = 0.0
    for pm, e in zip(fps, good):
        ring = coords(pm.find("k:Polygon/k:outerBoundaryIs/k:LinearRing/k:coordinates", ns))
        assert len(ring) == 5 and ring[0] == ring[-1]
        worst_px = max(worst_px, check_footprint(ring, e, project, corners, height_m))
    assert worst_px < 0.05, worst_px
    tp = folders["Targets"].findall("k:Placemark", ns)
    assert len(tp) == 2 * len(targets)
    for pm, t in zip(tp[0::2], targets):
        (x,) = coords(pm.find("k:Point/k:coordinates", ns))
        assert abs(x[0] - t["lon"]) < 2e-9 and abs(x[1] - t["lat"]) < 2e-9
    for pm, t in zip(tp[1::2], targets):
        ring = coords(pm.find("k:Polygon/k:outerBoundaryIs/k:LinearRing/k:coordinates", ns))
        d = data(pm)
        props = {"semi_major_m": float(d["semi_major_m"]), "semi_minor_m": float(d["semi_minor_m"]),
                 "major_bearing_deg": float(d["major_bearing_deg"])}
        assert len(ring) == 73 and ring[0] == ring[-1] and d["covariance"] == "full"
        # ExtendedData rounds the axes to 0.1 mm and the bearing to 0.01°.
        assert ellipse_check_loose(ring, props, t) < 0.02
    return {"exposures": len(exp), "footprints": len(fps), "targets": len(targets),
            "max_corner_px": worst_px}


def ellipse_check_loose(ring, props, t):
    k2 = 5.991464547107979
    a, b, th = props["semi_major_m"], props["semi_minor_m"], math.radians(props["major_bearing_deg"])
    u = np.array([math.cos(th), math.sin(th)])
    v = np.array([-math.sin(th), math.cos(th)])
    c = np.array(t["ecef_m"])
    enu = enu_from_ecef(t["lat"], t["lon"])
    worst = 0.0
    for p in ring[:-1]:
        d = enu @ (np.array(TO_ECEF.transform(*p)) - c)
        ne = np.array([d[1], d[0]])
        worst = max(worst, abs((ne @ u) ** 2 / a ** 2 + (ne @ v) ** 2 / b ** 2 - 1.0))
    return worst


def check_parquet(rec, out_dir):
    import duckdb
    import pyarrow as pa
    import pyarrow.parquet as pq
    from shapely import wkb
    eos, targets, _ = read_recording(rec)
    good = good_eos(eos)
    e_path, t_path = os.path.join(out_dir, "eos.parquet"), os.path.join(out_dir, "targets.parquet")
    t = pq.read_table(e_path)
    assert t.num_rows == len(good), (t.num_rows, len(good))
    types = {f.name: f.type for f in t.schema}
    want = {"frame": pa.uint64(), "image": pa.string(), "mid_gps_ns": pa.int64(),
            "gps_week": pa.int32(), "lat_deg": pa.float64(), "lon_deg": pa.float64(),
            "height_m": pa.float64(), "sigma_north_m": pa.float64(), "degraded": pa.bool_(),
            "omega_enu_deg": pa.float64(), "geometry": pa.binary()}
    for k, v in want.items():
        assert types[k] == v, (k, types[k], v)
    geo_meta = json.loads(pq.read_metadata(e_path).metadata[b"geo"])
    assert geo_meta["primary_column"] == "geometry" and geo_meta["columns"]["geometry"]["encoding"] == "WKB"
    rows = t.to_pylist()
    worst = 0.0
    for r, e in zip(rows, good):
        assert r["frame"] == e["exposure"]["frame"] and r["mid_gps_ns"] == e["exposure"]["mid_gps_ns"]
        assert r["image"] == name(e) and r["degraded"] is False
        lon, lat, h = geo(e["camera_ecef_m"])
        assert abs(r["lon_deg"] - lon) < 1e-11 and abs(r["lat_deg"] - lat) < 1e-11 and abs(r["height_m"] - h) < 1e-6
        g = wkb.loads(r["geometry"])
        assert g.geom_type == "Point" and g.has_z and abs(g.x - lon) < 1e-11 and abs(g.y - lat) < 1e-11
        assert abs(r["sigma_north_m"] - math.sqrt(e["covariance"][0][0])) < 1e-12
        assert r["gps_week"] == e["exposure"]["mid_gps_ns"] // WEEK_NS
        m = enu_from_ecef(lat, lon) @ rot_q(e["ecef_from_cam_wxyz"]) @ PHOTO_FROM_OPTICAL
        worst = max(worst, float(np.abs(opk_matrix(r["omega_enu_deg"], r["phi_enu_deg"], r["kappa_enu_deg"]) - m).max()))
    assert worst < 1e-9, worst
    tt = pq.read_table(t_path)
    assert tt.num_rows == len(targets) and tt.schema.field("u_px").type == pa.float64()
    for r, x in zip(tt.to_pylist(), targets):
        assert r["frame"] == x["frame"] and r["lat_deg"] == x["lat"] and r["lon_deg"] == x["lon"]
        assert r["sigma_east_m"] == x["sigma_neu_m"][1]
    con = duckdb.connect()
    n, fmin, fmax, ndeg = con.execute(
        f"SELECT count(*), min(frame), max(frame), sum(degraded::INT) FROM read_parquet('{e_path}')").fetchone()
    assert n == len(good) and ndeg == 0
    assert fmin == min(e["exposure"]["frame"] for e in good) and fmax == max(e["exposure"]["frame"] for e in good)
    dtypes = dict(con.execute(f"SELECT column_name, column_type FROM (DESCRIBE SELECT * FROM read_parquet('{e_path}'))").fetchall())
    assert dtypes["frame"] == "UBIGINT" and dtypes["mid_gps_ns"] == "BIGINT" and dtypes["lat_deg"] == "DOUBLE", dtypes
    (nt,) = con.execute(f"SELECT count(*) FROM read_parquet('{t_path}')").fetchone()
    assert nt == len(targets)
    # HEALTH: one row per device per recorded report, read here straight from the MCAP.
    reports = []
    for f in (sorted(glob.glob(os.path.join(rec, "*.mcap"))) if os.path.isdir(rec) else [rec]):
        with open(f, "rb") as fh:
            for _, _, msg in make_reader(fh).iter_messages(topics=["/health"]):
                reports.append((msg.log_time, json.loads(msg.data)))
    assert reports, "no /health in the recording"
    assert all(r["class"] == "HEALTH" for _, r in reports)
    want_rows = [(t, r, d) for t, r in reports for d in (r["devices"] or [None])]
    h_path = os.path.join(out_dir, "health.parquet")
    ht = pq.read_table(h_path)
    assert ht.num_rows == len(want_rows), (ht.num_rows, len(want_rows))
    assert ht.schema.field("device_ok").type == pa.bool_() and ht.schema.field("log_time_utc_ns").type == pa.uint64()
    for row, (t, r, dev) in zip(ht.to_pylist(), want_rows):
        assert row["log_time_utc_ns"] == t and row["status"] == r["status"] and row["eos"] == r["eos"]
        assert row["device"] == dev["name"] and row["device_ok"] == dev["ok"] and row["device_errors"] == dev["errors"]
        assert row["recording_state"] == (r.get("recording") or {}).get("state")
    devices = {d for _, _, d in con.execute(f"SELECT log_time_utc_ns, eos, device FROM read_parquet('{h_path}')").fetchall()}
    (nh, nok) = con.execute(f"SELECT count(*), sum(device_ok::INT) FROM read_parquet('{h_path}')").fetchone()
    assert nh == len(want_rows) and nok == sum(1 for _, _, d in want_rows if d and d["ok"])
    return {"eo_rows": n, "target_rows": nt, "health_rows": nh, "health_reports": len(reports), "devices": sorted(devices), "max_matrix_diff": worst, "duckdb_types": {k: dtypes[k] for k in ["frame", "mid_gps_ns", "degraded", "geometry"]}}


def main():
    kind, rec, path = sys.argv[1:4]
    extra = sys.argv[4:]
    fn = {
        "odm": lambda: check_odm(rec, path, float(extra[0])),
        "applanix": lambda: check_applanix(rec, path),
        "metashape": lambda: check_metashape(rec, path),
        "geojson": lambda: check_geojson(rec, path),
        "kml": lambda: check_kml(rec, path),
        "parquet": lambda: check_parquet(rec, path),
    }[kind]
    print(json.dumps(fn()))


if __name__ == "__main__":
    main()
