"""Shipped MOLT: which balls can be told from bare cloth and which are unique, and the frame box of
the table, for the bare-cloth test and the table scan of ``shipped.py``.

Private to the tracker. At the reset every ball's window is measured against the empty table
(``foreground_fraction``: a green ball on green baize differs over little of it, and is then never
tested for bare cloth), and against every other ball's window with its own colour model: a ball
none of them matches as well as a found ball must (the white, a colour; not a red among reds) is
unique, and only a unique ball is looked for over the whole table when it is lost. A window
found away from where a ball was (a wide search, the scan) must differ from the empty table
over FOUND_FF of it (``cloth_only``): a ball whose colours hardly differ from the baize matches
a spot mark as well as it matches itself.
"""
import math

import numpy as np
from numba import njit

from molt_core.tracker.kernels import lut_bin
from molt_core.tracker.layout import F_FF0, F_X, F_Y, FOUND_FF, I_HALF, I_K, I_UNIQUE, P_HFOUND
from molt_core.tracker.priors import frame_light
from molt_core.tracker.search import B0_SLOT, G_MM2PX, N_SV, T_SLOT, T_SQRTP, foreground_fraction, to_px


@njit(cache=True, nogil=True)
def window_coefficient(frame, lut, tab, k, x, y, half):
    """The rescaled Bhattacharyya coefficient of one ball's model (tab, k channels) over the
    window of half-size half about pixel (x, y), counted pixel by pixel (as ``window_score``)."""
    cnt = np.zeros(k)
    n = 0
    for yy in range(max(y - half, 0), min(y + half + 1, frame.shape[0])):
        for xx in range(max(x - half, 0), min(x + half + 1, frame.shape[1])):
            n += 1
            s = int(tab[T_SLOT, lut_bin(frame, lut, yy, xx)])
            if s >= 0:
                cnt[s] += 1.0
    if n == 0:
        return 0.0
    bc = 0.0
    for c in range(k):
        bc += tab[T_SQRTP, c] * math.sqrt(cnt[c] / n)
    b0 = tab[T_SQRTP, B0_SLOT]
    return min(max((min(bc, 1.0) - b0) / (1.0 - b0), 0.0), 1.0)


@njit(cache=True, nogil=True)
def bare_and_unique(frame, lut, tabs, ball_f, ball_i, params, memo):
    """At the reset: how much of each ball's window differs from the empty table (F_FF0), and
    whether no other ball's window matches its colours as well as a found ball (I_UNIQUE)."""
    nb = ball_f.shape[0]
    sv = np.zeros(N_SV)
    frame_light(frame, memo, params, ball_f, ball_i, sv)
    for b in range(nb):
        x = int(round(ball_f[b, F_X]))
        y = int(round(ball_f[b, F_Y]))
        ball_f[b, F_FF0] = foreground_fraction(frame, memo, x, y, int(ball_i[b, I_HALF]), sv)
        ball_i[b, I_UNIQUE] = 1
        for o in range(nb):
            if o != b and window_coefficient(frame, lut, tabs[b], int(ball_i[b, I_K]), int(round(ball_f[o, F_X])),
                                             int(round(ball_f[o, F_Y])), int(ball_i[b, I_HALF])) >= params[P_HFOUND]:
                ball_i[b, I_UNIQUE] = 0
                break


@njit(cache=True, nogil=True)
def table_box(geo):
    """The frame box (x0, y0, x1, y1) holding the table's corners."""
    x0 = 1e9
    y0 = 1e9
    x1 = -1e9
    y1 = -1e9
    for cx, cy in ((0.0, 0.0), (geo[0], 0.0), (0.0, geo[1]), (geo[0], geo[1])):
        px, py = to_px(geo[G_MM2PX:G_MM2PX + 9], cx, cy)
        x0 = min(x0, px)
        y0 = min(y0, py)
        x1 = max(x1, px)
        y1 = max(y1, py)
    return int(math.floor(x0)), int(math.floor(y0)), int(math.ceil(x1)) + 1, int(math.ceil(y1)) + 1


@njit(cache=True, nogil=True)
def cloth_only(frame, memo, sv, half, x, y):
    """True when the window of half-size half about pixel (x, y) (rounded) differs from the empty
    table (``foreground_fraction``, sv holding the frame's light) over less than FOUND_FF of it:
    bare cloth or a marking on it, not a ball."""
    return foreground_fraction(frame, memo, int(round(x)), int(round(y)), half, sv) < FOUND_FF
