"""numba kernels of the renderer: shaded, motion-blurred balls with soft shadows, and the
sensor stage (light gain, flicker rows, noise). Their NumPy references live in the tests."""
import numpy as np
from numba import njit

# balls[i, s] fields
B_X, B_Y, B_RAD, B_VIS, B_BRIGHT = 0, 1, 2, 3, 4
# shade[i] fields: diffuse light direction (lx, ly, lz), two highlight centres on the unit
# disc (h1x, h1y, h2x, h2y), highlight strength, ambient share
N_SHADE = 9


@njit(cache=True, nogil=True)
def _smooth(e0, e1, x):
    t = (x - e0) / (e1 - e0)
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    return t * t * (3.0 - 2.0 * t)


@njit(cache=True, nogil=True)
def draw_shadows(img, shadows, vis, strength):
    """Darken img (h, w, 3) uint8 in place under soft shadow discs.

    shadows: (n, S, K, 3) float64 centre x, y and radius in px of each ball's K lamp shadows
    at S exposure sub-samples; vis: (n, S) float64 0..1; strength: darkness at the core."""
    h, w = img.shape[0], img.shape[1]
    n, S, K = shadows.shape[0], shadows.shape[1], shadows.shape[2]
    for i in range(n):
        x0 = 1e9
        y0 = 1e9
        x1 = -1e9
        y1 = -1e9
        anyv = False
        for s in range(S):
            if vis[i, s] <= 0.0:
                continue
            anyv = True
            for k in range(K):
                r = shadows[i, s, k, 2] * 1.4 + 1.0
                x0 = min(x0, shadows[i, s, k, 0] - r)
                x1 = max(x1, shadows[i, s, k, 0] + r)
                y0 = min(y0, shadows[i, s, k, 1] - r)
                y1 = max(y1, shadows[i, s, k, 1] + r)
        if not anyv:
            continue
        ix0 = max(int(np.floor(x0)), 0)
        iy0 = max(int(np.floor(y0)), 0)
        ix1 = min(int(np.ceil(x1)), w - 1)
        iy1 = min(int(np.ceil(y1)), h - 1)
        for y in range(iy0, iy1 + 1):
            for x in range(ix0, ix1 + 1):
                acc = 0.0
                for s in range(S):
                    v = vis[i, s]
                    if v <= 0.0:
                        continue
                    for k in range(K):
                        dx = x - shadows[i, s, k, 0]
                        dy = y - shadows[i, s, k, 1]
                        rr = shadows[i, s, k, 2]
                        d = np.sqrt(dx * dx + dy * dy) / rr
                        acc += v * (1.0 - _smooth(0.55, 1.35, d))
                f = 1.0 - strength * acc / S
                if f < 0.25:
                    f = 0.25
                if f < 1.0:
                    for c in range(3):
                        img[y, x, c] = np.uint8(img[y, x, c] * f + 0.5)


@njit(cache=True, nogil=True)
def draw_balls(img, balls, shade, colours):
    """Composite shaded spheres over img (h, w, 3) uint8 in place, averaged over the exposure.

    balls: (n, S, 5) float64 per sub-sample centre x, y (px), radius (px), visibility 0..1
    (coverage multiplier; 0 = absent) and brightness 0..1 (darkening while sinking).
    shade: (n, 9) float64, see N_SHADE. colours: (n, 3) float64 BGR albedo in 0..255.
    Each pixel's coverage is the disc's area coverage (a 1 px linear ramp across the edge),
    so the blurred blob's centroid is the mean of the sub-sample centres.
    """
    h, w = img.shape[0], img.shape[1]
    n, S = balls.shape[0], balls.shape[1]
    acc = np.zeros(4)
    for i in range(n):
        x0 = 1e9
        y0 = 1e9
        x1 = -1e9
        y1 = -1e9
        anyv = False
        for s in range(S):
            if balls[i, s, B_VIS] <= 0.0:
                continue
            anyv = True
            r = balls[i, s, B_RAD] + 1.0
            x0 = min(x0, balls[i, s, B_X] - r)
            x1 = max(x1, balls[i, s, B_X] + r)
            y0 = min(y0, balls[i, s, B_Y] - r)
            y1 = max(y1, balls[i, s, B_Y] + r)
        if not anyv:
            continue
        ix0 = max(int(np.floor(x0)), 0)
        iy0 = max(int(np.floor(y0)), 0)
        ix1 = min(int(np.ceil(x1)), w - 1)
        iy1 = min(int(np.ceil(y1)), h - 1)
        lx = shade[i, 0]
        ly = shade[i, 1]
        lz = shade[i, 2]
        h1x = shade[i, 3]
        h1y = shade[i, 4]
        h2x = shade[i, 5]
        h2y = shade[i, 6]
        spec = shade[i, 7]
        amb = shade[i, 8]
        for y in range(iy0, iy1 + 1):
            for x in range(ix0, ix1 + 1):
                acc[0] = 0.0
                acc[1] = 0.0
                acc[2] = 0.0
                acc[3] = 0.0
                for s in range(S):
                    v = balls[i, s, B_VIS]
                    if v <= 0.0:
                        continue
                    rad = balls[i, s, B_RAD]
                    dx = x - balls[i, s, B_X]
                    dy = y - balls[i, s, B_Y]
                    d = np.sqrt(dx * dx + dy * dy)
                    cov = rad - d + 0.5
                    if cov <= 0.0:
                        continue
                    if cov > 1.0:
                        cov = 1.0
                    cov *= v
                    nx = dx / rad
                    ny = dy / rad
                    q = 1.0 - nx * nx - ny * ny
                    nz = np.sqrt(q) if q > 0.0 else 0.0
                    lam = nx * lx + ny * ly + nz * lz
                    if lam < 0.0:
                        lam = 0.0
                    diff = amb + (1.0 - amb) * lam
                    sp = spec * (np.exp(-((nx - h1x) ** 2 + (ny - h1y) ** 2) * 60.0)
                                 + 0.6 * np.exp(-((nx - h2x) ** 2 + (ny - h2y) ** 2) * 80.0))
                    b = balls[i, s, B_BRIGHT]
                    for c in range(3):
                        acc[c] += cov * b * (colours[i, c] * diff + 255.0 * sp)
                    acc[3] += cov
                if acc[3] <= 0.0:
                    continue
                a = acc[3] / S
                for c in range(3):
                    val = img[y, x, c] * (1.0 - a) + acc[c] / S
                    if val > 255.0:
                        val = 255.0
                    img[y, x, c] = np.uint8(val + 0.5)


@njit(cache=True, nogil=True)
def sensor(img, gain, row_gain, noise, offs, sigma, colour, out):
    """out = clip(tone(img * gain * row_gain) + noise), rounded to uint8.

    img, out: (h, w, 3) uint8. gain: (h, w) float32 light fall-off. row_gain: (h,) float32
    (flicker per sensor row, lights). noise: (2, H, W, 3) float32 unit Gaussian banks, H >= h,
    W >= w; offs: (4,) int64 row/column offsets into bank 0 and bank 1. sigma: noise level in
    8-bit levels at mid grey; it grows linearly with brightness (shot noise), from 0.6 sigma
    at black to 1.3 sigma at white. colour: (4,) float32 white-balance gains for B, G, R and
    a saturation factor (1 keeps the colours, < 1 washes them towards grey)."""
    h, w = img.shape[0], img.shape[1]
    oy0, ox0, oy1, ox1 = offs[0], offs[1], offs[2], offs[3]
    s0 = np.float32(sigma * 0.6 * 0.70710678)
    s1 = np.float32(sigma * 0.7 / 255.0 * 0.70710678)
    use_noise = sigma > 0.0
    wb0 = colour[0]
    wb1 = colour[1]
    wb2 = colour[2]
    sat = colour[3]
    third = np.float32(1.0 / 3.0)
    for y in range(h):
        rg = row_gain[y]
        src = img[y]
        dst = out[y]
        gy = gain[y]
        na = noise[0, y + oy0]
        nb = noise[1, y + oy1]
        for x in range(w):
            g = gy[x] * rg
            v0 = np.float32(src[x, 0]) * g * wb0
            v1 = np.float32(src[x, 1]) * g * wb1
            v2 = np.float32(src[x, 2]) * g * wb2
            m = (v0 + v1 + v2) * third
            v0 = m + sat * (v0 - m)
            v1 = m + sat * (v1 - m)
            v2 = m + sat * (v2 - m)
            for c in range(3):
                v = v0 if c == 0 else (v1 if c == 1 else v2)
                if use_noise:
                    v += (s0 + s1 * v) * (na[x + ox0, c] + nb[x + ox1, c])
                v += np.float32(0.5)
                if v < 0.0:
                    v = np.float32(0.0)
                elif v > 255.0:
                    v = np.float32(255.0)
                dst[x, c] = np.uint8(v)
