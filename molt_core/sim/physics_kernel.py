"""The numba kernel of ``molt_core.sim.physics``: event-driven linear motion inside fixed time
steps, friction at the end of each step. Called only through ``physics.simulate_motion``,
which validates and allocates everything; the tests compare it with a NumPy integrator.

integrate(pos (n, 2), vel (n, 2), roll (n, 2), act (n,) bool, rad (n,), geo (2,) = L, W,
segs (S, 5) cushion segments, pockets (P, 3), pk_line (P, 2) each pocket's point on the cushion
lines (its centre unless the hole is set back), prm (9,) constants, every (samples per step),
out_pos (T, n, 2), out_vel (T, n, 2) float32, out_act (T, n), ev_f (E, 3), ev_i (E, 3),
pot_t (n,), pot_k (n,)) -> (3,) [samples written, events written, time the last ball stopped].
"""
import numpy as np
from numba import njit

# Event kinds in the kernel's event table.
EV_COLLISION = 1
EV_CUSHION = 2
EV_POT = 3
EV_REST = 4


@njit(cache=True, nogil=True)
def _toi_ball(px, py, vx, vy, qx, qy, wx, wy, rsum):
    """Earliest t >= 0 at which two linearly moving discs touch while approaching, else inf."""
    dx = qx - px
    dy = qy - py
    rx = wx - vx
    ry = wy - vy
    b = dx * rx + dy * ry
    if b >= 0.0:
        return np.inf
    c = dx * dx + dy * dy - rsum * rsum
    if c <= 0.0:
        return 0.0
    a = rx * rx + ry * ry
    disc = b * b - a * c
    if disc < 0.0:
        return np.inf
    return (-b - np.sqrt(disc)) / a


@njit(cache=True, nogil=True)
def _record(ev_f, ev_i, n_ev, kind, t, a, b, x, y):
    if n_ev < ev_f.shape[0]:
        ev_f[n_ev, 0] = t
        ev_f[n_ev, 1] = x
        ev_f[n_ev, 2] = y
        ev_i[n_ev, 0] = kind
        ev_i[n_ev, 1] = a
        ev_i[n_ev, 2] = b
    return n_ev + 1


@njit(cache=True, nogil=True)
def integrate(pos, vel, roll, act, rad, geo, segs, pockets, pk_line, prm, every,
               out_pos, out_vel, out_act, ev_f, ev_i, pot_t, pot_k):
    mu_s = prm[0]
    mu_r = prm[1]
    g = prm[2]
    e_b = prm[3]
    e_c = prm[4]
    t_loss = prm[5]
    roll_frac = prm[6]
    dt = prm[7]
    t_max = prm[8]
    n = pos.shape[0]
    n_seg = segs.shape[0]
    n_pk = pockets.shape[0]
    L = geo[0]
    W = geo[1]
    moving = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        moving[i] = act[i] and (vel[i, 0] != 0.0 or vel[i, 1] != 0.0 or roll[i, 0] != 0.0 or roll[i, 1] != 0.0)
    n_ev = 0
    n_out = 0
    step = 0
    t = 0.0
    t_end = 0.0
    while True:
        if step % every == 0:
            if n_out < out_pos.shape[0]:
                for i in range(n):
                    out_pos[n_out, i, 0] = pos[i, 0]
                    out_pos[n_out, i, 1] = pos[i, 1]
                    out_vel[n_out, i, 0] = vel[i, 0]
                    out_vel[n_out, i, 1] = vel[i, 1]
                    out_act[n_out, i] = act[i]
                n_out += 1
        any_moving = False
        for i in range(n):
            if moving[i]:
                any_moving = True
        if (not any_moving and step % every == 0) or t >= t_max or n_out >= out_pos.shape[0]:
            break  # (the last sample, taken above, shows every ball still)
        # --- event-driven linear motion inside [t, t + dt] ---
        rem = dt
        t_in = t
        n_step_events = 0
        while n_step_events < 256:
            best = rem
            kind = 0
            ia = -1
            ib = -1
            for i in range(n):
                if not moving[i]:
                    continue
                vx = vel[i, 0]
                vy = vel[i, 1]
                r = rad[i]
                for s in range(n_seg):
                    x0 = segs[s, 0]
                    y0 = segs[s, 1]
                    ex = segs[s, 2] - x0
                    ey = segs[s, 3] - y0
                    ln = np.sqrt(ex * ex + ey * ey)
                    tx = ex / ln
                    ty = ey / ln
                    nx = ty   # inward normal: the segments run clockwise round the table
                    ny = -tx
                    nx = -nx
                    ny = -ny
                    dist = (pos[i, 0] - x0) * nx + (pos[i, 1] - y0) * ny
                    vn = vx * nx + vy * ny
                    if vn < 0.0 and dist > 0.0:
                        tc = (dist - r) / (-vn)
                        if tc < 0.0:
                            tc = 0.0
                        if tc < best:
                            cx = pos[i, 0] + vx * tc - x0
                            cy = pos[i, 1] + vy * tc - y0
                            along = cx * tx + cy * ty
                            if 0.0 <= along <= ln:
                                best = tc
                                kind = EV_CUSHION
                                ia = i
                                ib = s
                    if n_pk > 0:
                        # the two jaw points (segment ends) as fixed discs of radius 0
                        for e in range(2):
                            jx = segs[s, 2 * e]
                            jy = segs[s, 2 * e + 1]
                            tc = _toi_ball(pos[i, 0], pos[i, 1], vx, vy, jx, jy, 0.0, 0.0, r)
                            if tc < best:
                                best = tc
                                kind = EV_CUSHION + 100 + e
                                ia = i
                                ib = s
                for k in range(n_pk):
                    dx = pos[i, 0] - pockets[k, 0]
                    dy = pos[i, 1] - pockets[k, 1]
                    rp = pockets[k, 2]
                    c = dx * dx + dy * dy - rp * rp
                    bb = dx * vx + dy * vy
                    if c <= 0.0:
                        tc = 0.0
                    elif bb < 0.0:
                        a = vx * vx + vy * vy
                        disc = bb * bb - a * c
                        tc = np.inf
                        if disc >= 0.0:
                            tc = (-bb - np.sqrt(disc)) / a
                    else:
                        tc = np.inf
                    if tc < best:
                        best = tc
                        kind = EV_POT
                        ia = i
                        ib = k
                for j in range(n):
                    if j == i or not act[j]:
                        continue
                    if moving[j] and j < i:
                        continue  # the pair was examined from j
                    tc = _toi_ball(pos[i, 0], pos[i, 1], vx, vy, pos[j, 0], pos[j, 1], vel[j, 0], vel[j, 1], r + rad[j])
                    if tc < best:
                        best = tc
                        kind = EV_COLLISION
                        ia = i
                        ib = j
            if kind == 0:
                break
            # advance everything to the event
            for i in range(n):
                if moving[i]:
                    pos[i, 0] += vel[i, 0] * best
                    pos[i, 1] += vel[i, 1] * best
            rem -= best
            t_ev = t_in + (dt - rem)
            n_step_events += 1
            if kind == EV_COLLISION:
                i = ia
                j = ib
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                d = np.sqrt(dx * dx + dy * dy)
                nx = dx / d
                ny = dy / d
                app = (vel[i, 0] - vel[j, 0]) * nx + (vel[i, 1] - vel[j, 1]) * ny
                if app > 0.0:
                    imp = 0.5 * (1.0 + e_b) * app
                    vel[i, 0] -= imp * nx
                    vel[i, 1] -= imp * ny
                    vel[j, 0] += imp * nx
                    vel[j, 1] += imp * ny
                    moving[j] = True
                    moving[i] = True
                    a_id = i
                    b_id = j
                    if j < i:
                        a_id = j
                        b_id = i
                    n_ev = _record(ev_f, ev_i, n_ev, EV_COLLISION, t_ev, a_id, b_id,
                                   pos[i, 0] + nx * rad[i], pos[i, 1] + ny * rad[i])
            elif kind == EV_POT:
                i = ia
                act[i] = False
                moving[i] = False
                vel[i, 0] = 0.0
                vel[i, 1] = 0.0
                roll[i, 0] = 0.0
                roll[i, 1] = 0.0
                pot_t[i] = t_ev
                pot_k[i] = ib
                if t_ev > t_end:
                    t_end = t_ev
                n_ev = _record(ev_f, ev_i, n_ev, EV_POT, t_ev, i, ib, pos[i, 0], pos[i, 1])
            else:
                i = ia
                s = ib
                if kind == EV_CUSHION:
                    ex = segs[s, 2] - segs[s, 0]
                    ey = segs[s, 3] - segs[s, 1]
                    ln = np.sqrt(ex * ex + ey * ey)
                    nx = -ey / ln
                    ny = ex / ln
                else:
                    e = kind - EV_CUSHION - 100
                    nx = pos[i, 0] - segs[s, 2 * e]
                    ny = pos[i, 1] - segs[s, 2 * e + 1]
                    d = np.sqrt(nx * nx + ny * ny)
                    nx /= d
                    ny /= d
                vn = vel[i, 0] * nx + vel[i, 1] * ny
                if vn < 0.0:
                    vtx = vel[i, 0] - vn * nx
                    vty = vel[i, 1] - vn * ny
                    vn2 = -e_c * vn
                    vel[i, 0] = vtx * (1.0 - t_loss) + vn2 * nx
                    vel[i, 1] = vty * (1.0 - t_loss) + vn2 * ny
                    un = roll[i, 0] * nx + roll[i, 1] * ny
                    utx = roll[i, 0] - un * nx
                    uty = roll[i, 1] - un * ny
                    roll[i, 0] = utx + roll_frac * vn2 * nx
                    roll[i, 1] = uty + roll_frac * vn2 * ny
                    n_ev = _record(ev_f, ev_i, n_ev, EV_CUSHION, t_ev, i, int(segs[s, 4]), pos[i, 0], pos[i, 1])
        for i in range(n):
            if moving[i]:
                pos[i, 0] += vel[i, 0] * rem
                pos[i, 1] += vel[i, 1] * rem
        # a ball pushed over the baize edge (a squeezed jaw) drops into the nearest pocket
        if n_pk > 0:
            for i in range(n):
                if act[i] and (pos[i, 0] < 0.0 or pos[i, 0] > L or pos[i, 1] < 0.0 or pos[i, 1] > W):
                    kbest = 0
                    dbest = np.inf
                    for k in range(n_pk):
                        d = (pos[i, 0] - pockets[k, 0]) ** 2 + (pos[i, 1] - pockets[k, 1]) ** 2
                        if d < dbest:
                            dbest = d
                            kbest = k
                    if moving[i] and (pockets[kbest, 0] != pk_line[kbest, 0] or pockets[kbest, 1] != pk_line[kbest, 1]):
                        # a hole set back from the line: a ball in its mouth rolling into it
                        # drops when it reaches the circle (the pot event above), not here
                        dx = pos[i, 0] - pockets[kbest, 0]
                        dy = pos[i, 1] - pockets[kbest, 1]
                        bb = dx * vel[i, 0] + dy * vel[i, 1]
                        a = vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]
                        c = dx * dx + dy * dy - pockets[kbest, 2] * pockets[kbest, 2]
                        if bb < 0.0 and bb * bb - a * c >= 0.0:
                            continue
                    act[i] = False
                    moving[i] = False
                    vel[i, 0] = 0.0
                    vel[i, 1] = 0.0
                    pot_t[i] = t + dt
                    pot_k[i] = kbest
                    t_end = max(t_end, t + dt)
                    n_ev = _record(ev_f, ev_i, n_ev, EV_POT, t + dt, i, kbest, pos[i, 0], pos[i, 1])
        t += dt
        step += 1
        # --- friction over the step ---
        for i in range(n):
            if not moving[i]:
                continue
            sx = vel[i, 0] - roll[i, 0]
            sy = vel[i, 1] - roll[i, 1]
            slip = np.sqrt(sx * sx + sy * sy)
            if slip > 3.5 * mu_s * g * dt:
                dv = mu_s * g * dt / slip
                vel[i, 0] -= dv * sx
                vel[i, 1] -= dv * sy
                roll[i, 0] += 2.5 * dv * sx
                roll[i, 1] += 2.5 * dv * sy
            else:
                vx = (5.0 * vel[i, 0] + 2.0 * roll[i, 0]) / 7.0
                vy = (5.0 * vel[i, 1] + 2.0 * roll[i, 1]) / 7.0
                sp = np.sqrt(vx * vx + vy * vy)
                dec = mu_r * g * dt
                if sp <= dec:
                    t_rest = t - dt + sp / (mu_r * g)
                    vel[i, 0] = 0.0
                    vel[i, 1] = 0.0
                    roll[i, 0] = 0.0
                    roll[i, 1] = 0.0
                    moving[i] = False
                    if t_rest > t_end:
                        t_end = t_rest
                    n_ev = _record(ev_f, ev_i, n_ev, EV_REST, t_rest, i, -1, pos[i, 0], pos[i, 1])
                else:
                    f = (sp - dec) / sp
                    vel[i, 0] = vx * f
                    vel[i, 1] = vy * f
                    roll[i, 0] = vel[i, 0]
                    roll[i, 1] = vel[i, 1]
    res = np.zeros(3)
    res[0] = n_out
    res[1] = n_ev
    res[2] = t_end
    return res
