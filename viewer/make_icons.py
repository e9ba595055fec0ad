"""Draw the home-screen icons (appliance/static/icons/icon-192.png, icon-512.png): favicon.svg's
picture (two balls on the baize inside the rail) on a full-bleed background, so the icon also
works as a "maskable" one (the motif inside the central 80 %). Run: python viewer/make_icons.py"""
from pathlib import Path

import cv2
import numpy as np

OUT = Path(__file__).resolve().parents[1] / "appliance" / "static" / "icons"


def icon(size: int) -> np.ndarray:
    s = size / 64.0
    img = np.empty((size, size, 3), np.uint8)
    img[:] = (26, 35, 16)  # the theme colour #10231a, BGR

    def p(x: float, y: float):
        return int(round(x * s)), int(round(y * s))

    cv2.rectangle(img, p(8, 14), p(56, 50), (23, 50, 90), -1, cv2.LINE_AA)       # rail #5a3217
    cv2.rectangle(img, p(12, 18), p(52, 46), (58, 96, 18), -1, cv2.LINE_AA)      # baize #12603a
    cv2.circle(img, p(26, 32), int(round(5 * s)), (235, 242, 242), -1, cv2.LINE_AA)
    cv2.circle(img, p(40, 29), int(round(5 * s)), (13, 13, 204), -1, cv2.LINE_AA)
    return img


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    for n in (192, 512):
        cv2.imwrite(str(OUT / f"icon-{n}.png"), icon(n))
