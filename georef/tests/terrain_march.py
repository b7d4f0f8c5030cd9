#!/usr/bin/env python3
"""Independent ray march over a GeoTIFF DEM (georef/tests/terrain_numpy.rs writes the inputs).

Usage: terrain_march.py JOB.json  — JOB: {"dem": path, "geoid": path or null, "rays":
[[ox, oy, oz, dx, dy, dz], ...]} (ECEF m, unit direction). Prints one JSON list, per ray
[x, y, z, lat_deg, lon_deg, h_m] of the first intersection or null.

Own code throughout, nothing of georef: the DEM is read with tifffile (its pixels and its
GeoTIFF tags: ModelPixelScale 33550, ModelTiepoint 33922, GeoKeyDirectory 34735 for
PixelIsArea, GDAL_NODATA 42113) and interpolated bilinearly between nodes here; geodetic
coordinates come from PROJ (pyproj EPSG:4978 -> EPSG:4979); the geoid undulation (orthometric
DEMs) from PROJ's vgridshift on the grid. The march samples the whole ray at an eighth of a
cell (georef: half), vectorised with numpy, and bisects the first bracket to 1e-7 m.
"""
import json
import math
import sys

import numpy as np
import tifffile
from pyproj import Transformer

job = json.load(open(sys.argv[1]))
with tifffile.TiffFile(job["dem"]) as tf:
    page = tf.pages[0]
    z = page.asarray().astype(np.float64)
    tags = {t.code: t.value for t in page.tags.values()}
scale, tie = tags[33550], tags[33922]
keys = list(tags[34735])
area = any(keys[i] == 1025 and keys[i + 3] == 1 for i in range(4, len(keys), 4))
nodata = float(str(tags[42113]).strip("\0 ")) if 42113 in tags else None
rows, cols = z.shape
west = tie[3] - tie[0] * scale[0] + (0.5 * scale[0] if area else 0.0)
north = tie[4] + tie[1] * scale[1] - (0.5 * scale[1] if area else 0.0)
dx, dy = scale[0], scale[1]

to_geo = Transformer.from_crs("EPSG:4978", "EPSG:4979")  # x, y, z -> lat, lon, h
geoid = None
if job["geoid"]:
    geoid = Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        f"+step +proj=vgridshift +grids={job['geoid']} +multiplier=1")


def dem_h(lat, lon):
    """Bilinear DEM height (NaN outside or on nodata), ellipsoidal."""
    gx = (lon - west) / dx
    gy = (north - lat) / dy  # row 0 is the north edge
    ix = np.floor(gx)
    iy = np.floor(gy)
    inside = (gx >= 0) & (gx <= cols - 1) & (gy >= 0) & (gy <= rows - 1)
    ix = np.clip(ix, 0, cols - 2).astype(int)
    iy = np.clip(iy, 0, rows - 2).astype(int)
    fx, fy = gx - ix, gy - iy
    v = (z[iy, ix] * (1 - fx) * (1 - fy) + z[iy, ix + 1] * fx * (1 - fy)
         + z[iy + 1, ix] * (1 - fx) * fy + z[iy + 1, ix + 1] * fx * fy)
    if nodata is not None:
        bad = ((z[iy, ix] == nodata) | (z[iy, ix + 1] == nodata) | (z[iy + 1, ix] == nodata)
               | (z[iy + 1, ix + 1] == nodata))
        v = np.where(bad, np.nan, v)
    v = np.where(inside, v, np.nan)
    if geoid is not None:
        n = np.array(geoid.transform(np.atleast_1d(lon), np.atleast_1d(lat),
                                     np.zeros(np.size(lat)))[2])
        v = v + n.reshape(np.shape(v))
    return v


def above(o, d, t):
    p = o[None, :] + np.atleast_1d(t)[:, None] * d[None, :]
    lat, lon, h = to_geo.transform(p[:, 0], p[:, 1], p[:, 2])
    lat, lon, h = np.asarray(lat), np.asarray(lon), np.asarray(h)
    return h - dem_h(lat, lon), p, lat, lon, h


cell_m = min(dy * 111_000.0, dx * 111_000.0 * math.cos(math.radians(abs(north))))
out = []
for r in job["rays"]:
    o, d = np.array(r[:3]), np.array(r[3:])
    t = np.arange(0.0, job["max_range_m"], cell_m / 8.0)
    f = above(o, d, t)[0]
    below = np.nonzero(f <= 0)[0]
    if len(below) == 0 or below[0] == 0 or np.isnan(f[below[0] - 1]):
        out.append(None)
        continue
    lo, hi = t[below[0] - 1], t[below[0]]
    while hi - lo > 1e-7:
        mid = 0.5 * (lo + hi)
        fm = above(o, d, mid)[0][0]
        if fm > 0:
            lo = mid
        else:
            hi = mid
    _, p, lat, lon, h = above(o, d, 0.5 * (lo + hi))
    out.append([p[0, 0], p[0, 1], p[0, 2], float(lat[0]), float(lon[0]), float(h[0])])
print(json.dumps(out))
