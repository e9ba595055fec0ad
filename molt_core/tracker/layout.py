"""Array layouts and fixed constants of the shipped MOLT kernels (shipped.py, priors.py).

ball_f (n_balls, NF) float64 and ball_i (n_balls, NI) int64 hold each ball's state; params is
the tunables (P_*) followed by the geo block (search.make_geo) and the light samples;
out (n_balls, NO) float64 is what one frame reports.
"""
# ball_f columns
F_X, F_Y, F_VX, F_VY, F_Z, F_R, F_RE, F_LX, F_LY, F_LN, F_H, F_SX, F_SY = range(13)
F_B = 13  # six values: the three best sites of the last search
F_DIAM, F_OX, F_OY, F_RMM, F_MX, F_MY, F_DX, F_DY = 19, 20, 21, 22, 23, 24, 25, 26
F_CUEX, F_CUEY, F_CUEN = 27, 28, 29  # cue ball: where the cue and hand are, seen from it (smoothed)
F_SHX, F_SHY, F_SHS = 30, 31, 32  # unit direction and speed (px/frame) a strike or hit sent it off at
F_FF0 = 33  # share of its window that differed from the empty table at the reset (green on green: low)
NF = 34
# ball_i columns
I_OFF, I_N, I_STATE, I_LOST, I_K, I_HALF, I_CUE, I_FOUND, I_POCKET, I_SWAP, I_LOCKED, I_SEEN = range(12)
# I_SEEN: 0 while a ball is lost after something touched it (it keeps searching widely)
I_INPOCKET = 12  # consecutive frames seen inside a pocket mouth after a path into it
I_STRUCK = 13    # frames since a strike or hit sent it off from rest (0: not lately)
I_BARE = 14      # consecutive frames unseen with its window looking like the empty table
I_UNIQUE = 15    # 1 if at the reset no other ball's window matched its colours (the white, a colour)
NI = 16
ON_TABLE, POTTED, SINKING = 0, 1, 2
# params
P_ALPHA, P_HFOUND, P_HLOST, P_RSMIN, P_RSSPEED, P_SIGMIN, P_EXPOSURE, P_LOCKTOL = range(8)
P_FLAGS, P_GAP, P_BLURW, P_POTN, P_CONTACT, P_GROW, P_SINK, P_SIGWIDE = range(8, 16)
P_LOSTWIDE, P_RSLOCK, P_SAMPLES, P_FGTHR = 16, 17, 18, 19
P_GEO = 20  # geo block as in search.site_zone
# flags
HARD, MOTION, BLUR, SUBPX, LOCK, POTPATH, RECOVER = 1, 2, 4, 8, 16, 32, 64
LOCK_FREEZE = 8.0  # frames after which a lock's reported centre no longer moves
BODY = 0.9  # a lost ball's window may not sit within BODY * (r1 + r2) of an accepted ball
CUE_IN, CUE_OUT = 1.6, 8.0  # the annulus (in radii) about the cue ball where the cue is looked for
CUE_MIN_PX = 4.0  # foreign pixels (of the quarter sampled) needed there to trust the cue's direction
CUE_REACH = 0.75  # the strike search runs this share of the exploration radius along the shot
STRUCK_FRAMES = 3  # after a strike or hit, for this many frames its line beats any look-alike
LOCK_KEEP = 0.85  # the locked cue ball matching below this share of its usual weight is not taken as seen
# bare cloth: a ball unseen whose window (at the reset differing from the empty table over at
# least BARE_TESTABLE of it) differs over less than BARE_FF of it for BARE_FRAMES frames in a
# row is not there (measured on hard snooker seeds 0-3: a ball present, also under an arm or
# the cue, >= 0.92; the bare cloth where the white was, 0.01-0.39; a green ball on green
# baize 0.09-0.37, so it is never tested). A locked one is then unlocked (searched for as
# lost); a unique one is looked for over the whole table every SCAN_EVERY frames.
BARE_TESTABLE = 0.8
BARE_FF = 0.5
BARE_FRAMES = 3
SCAN_EVERY = 2
SCAN = 4  # ``how``: found by the table scan
# a window found by a wide search or the table scan that differs from the empty table over less
# than FOUND_FF of it is the cloth's own marking (a spot, a line), not a ball: measured on
# snooker realistic/hard/halfrate seeds 0-3 (found within a radius of a ball, the window at its
# centre: a green ball on green baize >= 0.09, any other ball >= 0.69; the blue's spot mark,
# bare once the blue has left it, 0.00-0.03, where a green ball's colours matched 0.77)
FOUND_FF = 0.06
# out columns
O_X, O_Y, O_Z, O_POTTED, O_UNCERTAIN, O_H, O_LOCKED, O_FOUND, O_INPOCKET = range(9)
NO = 9
