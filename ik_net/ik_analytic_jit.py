"""Compiled kernel of ik_net.ik_analytic: the closed-form planar solve and the tool-pitch search,
scalar code compiled by numba (one target per loop iteration; the batch runs the same loop).

The search minimises a branch's score over the tool pitch gamma: the largest of the pitch
joints' limit violations (negative inside: minus the smallest margin), of the wrist's shortfall
out of the 2-link annulus, and of the target's distance off the arm plane. Each joint's
violation |wrap(t - mid)| - half is the larger of two smooth "pieces" +-(t - mid) - half, so the
score is the upper envelope of a few smooth functions of gamma whose derivatives are closed form.

1. The pitches that keep the wrist inside the 2-link annulus are closed-form arcs (the wrist
   circles the target at L4): each arc is scanned at ARC_POINTS_PER_RAD points (at least
   ARC_MIN_POINTS), crowded towards its ends as 1 - cos does, where the elbow moves as the
   square root of the pitch. Each point gives the score and the slope of its active piece.
2. An interval whose left slope is negative and right slope positive holds a local minimum;
   it is refined by Newton steps on the difference of the two pieces active at the bracket
   ends (their crossing: two joints equally near their limits, or one joint at the middle of
   its range), or secant steps on the slope when one piece is active at both ends (a smooth
   minimum), safeguarded by bisection. Where a third piece was active at an end, its crossing
   with the minimum's piece is solved too (two kinks either side of a peaking margin).
3. An interval whose slopes do not change sign can still hide a kink: when the piece active at
   its start is falling by its end (or the end's piece rising at its start), their crossing is
   solved and scored.
Targets with no in-limit solution also get a plain scan of the whole pitch range (SCAN_POINTS).

Every minimum is refined to machine precision. Measured against the old 96-point scan +
ternary search (tests/ik_net/test_ik_analytic_reference.py keeps it): on 3 arms x (10,000 +
50,000) targets, no margin worse, joints the same to 1e-6 rad except where the margin is
larger (the old search settling in a worse basin, ~0.2 % of targets on the mirrored arm).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# Compiled once and cached on disk (__pycache__); a division by zero gives inf / nan (which the
# code guards against) instead of Python's check-and-raise on every division.
JIT = {"cache": True, "error_model": "numpy"}

ARC_POINTS_PER_RAD = 4.0  # coarse scan of each arc of pitches keeping the wrist in reach
ARC_MIN_POINTS = 6
EDGE_IN_RAD = 1e-9  # arc ends this far inside the annulus' edge, where slopes are finite
SCAN_POINTS = 24  # coarse scan of the whole pitch range, for unreachable targets only
MAX_REFINE = 60  # Newton / secant / bisection steps per interval (about 5 are typical)
STEP_TOL_RAD = 1e-13  # a refinement stops when its step is this small
PI = math.pi
TWO_PI = 2.0 * math.pi
OFF_PLANE_TOL_M = 1e-7  # REACH_TOL_M * 0.01, as the numpy score had it

# Layout of the per-arm constant vector (built by ik_analytic.Geometry).
L2, L3, L4, D1, A1, UP, YAW_LO, YAW_HI = range(8)
MID = 8  # MID + i: middle of pitch joint i's range (i = 1..3 -> 9..11), DH-angle space
HALF = 12  # HALF + i: half of that range (13..15)
G_LO, G_HI, SCALE, BOUND_ELBOW_UP, BOUND_ELBOW_DOWN = 16, 17, 18, 19, 20
OFFSET = 21  # OFFSET + j: DH theta offset of joint j (21..24)
LOWER = 25  # joint limits, joint-value space (25..28, 29..32)
UPPER = 29
DH = 33  # DH + 5 j + (0..4): theta offset, d, a, cos alpha, sin alpha of joint j
REACH_TOL = DH + 20  # ik_result.REACH_TOL_M
LINK_SQ_SUM = REACH_TOL + 1  # L2^2 + L3^2
INV_2_L2_L3 = REACH_TOL + 2  # 1 / (2 L2 L3)
REACH_OUTER_SQ = REACH_TOL + 3  # (L2 + L3)^2 (a bound on |wrist|^2: the exact test is on |wrist|)
REACH_INNER_SQ = REACH_TOL + 4  # (L2 - L3)^2
N_CONSTANTS = REACH_TOL + 5

# Active pieces: 0..5 the pitch joints' (see _piece), 6 the reach shortfall, 7 off-plane; + OUTSIDE
# when the wrist is out of the annulus (the elbow clipped straight or folded: other functions).
REACH_PIECE = 6
OFF_PIECE = 7
OUTSIDE = 8
# solve_one's scratch: the answer's DH angles in work[0:4], then per branch j = 0..3 its yaw,
# in-plane reach u, off-plane term, score bound, score and pitch at work[W_... + j].
W_YAW, W_U, W_OFF, W_BOUND, W_SCORE, W_PITCH = 4, 8, 12, 16, 20, 24
WORK_SIZE = 28
SCAN_BUFFER_POINTS = 32  # _scan's points: at most 8 pi + 2 on an arc, SCAN_POINTS on the range
SCAN_SLOT = 10  # a scan point in the buffer: its pitch, then its _point tuple
PARALLEL_CHUNKS = 64  # rows are shared among threads in this many chunks


@njit(**JIT)
def _wrap(a):
    """wrap_angle: into (-pi, pi], as ik_result.wrap_angle computes it."""
    return PI - (PI - a) % TWO_PI


@njit(**JIT)
def _wrap_fast(a):
    """_wrap to rounding (a floor, not Python's float modulo: the search's inner loop); an
    angle already in [-pi, pi) is returned as is, as the floor would (and without its divide)."""
    if -PI <= a < PI:
        return a
    return a - TWO_PI * math.floor((a + PI) / TWO_PI)


@njit(**JIT)
def _point(k, u, v, e, g):
    """Everything the search needs at one pitch: the pitch joints' deviations from the
    middle of their ranges (dev2, dev3, dev4), their slopes, the reach piece and its slope.
    Two divides (the inner loop of the search: reciprocals are the arm's constants)."""
    l2, l3, l4 = k[L2], k[L3], k[L4]
    c, s = math.cos(g), math.sin(g)
    wu = u - l4 * c
    wv = v - l4 * s
    d2 = wu * wu + wv * wv
    cos3 = (d2 - k[LINK_SQ_SUM]) * k[INV_2_L2_L3]
    inside = -1.0 < cos3 < 1.0
    cos3 = min(max(cos3, -1.0), 1.0)
    sin3 = math.sqrt(1.0 - cos3 * cos3)
    t3 = e * math.acos(cos3)
    # t2 = atan2(wrist) - atan2(L3 sin t3, L2 + L3 cos t3): one atan2 of the rotated wrist
    ex, ey = l2 + l3 * cos3, l3 * e * sin3
    t2 = math.atan2(wv * ex - wu * ey, wu * ex + wv * ey)
    t4 = g - t2 - t3
    dd2 = 2.0 * l4 * (wu * s - wv * c)
    inv_d2 = 1.0 / d2 if d2 > 0.0 else 0.0
    dalpha = -l4 * (wu * c + wv * s) * inv_d2
    dt3 = 0.0
    if inside and sin3 > 1e-300:
        dt3 = -e * dd2 * k[INV_2_L2_L3] / sin3
    dt2 = dalpha - (l3 * l3 + l2 * l3 * cos3) * inv_d2 * dt3
    dt4 = 1.0 - dt2 - dt3
    dev2 = _wrap_fast(t2 - k[MID + 1])
    dev3 = _wrap_fast(t3 - k[MID + 2])
    dev4 = _wrap_fast(t4 - k[MID + 3])
    reach, dreach = -np.inf, 0.0
    if d2 > k[REACH_OUTER_SQ] or d2 < k[REACH_INNER_SQ]:  # the wrist out of the annulus
        dist = math.sqrt(d2)
        over, under = dist - (l2 + l3), abs(l2 - l3) - dist
        if over > 0.0 or under > 0.0:
            ddist = dd2 / (2.0 * dist) if dist > 0.0 else 0.0
            reach, dreach = (over, ddist) if over >= under else (under, -ddist)
            reach *= k[SCALE]
            dreach *= k[SCALE]
    return dev2, dev3, dev4, dt2, dt3, dt4, reach, dreach, 0.0 if inside else 1.0


@njit(**JIT)
def _piece(k, p, off_term, piece):
    """Value and slope of one piece at a point p (a _point tuple). Pieces 2 (i - 1) + (0, 1)
    are +dev_i - half_i and -dev_i - half_i of pitch joint i = 1..3."""
    piece %= OUTSIDE
    if piece == REACH_PIECE:
        return p[6], p[7]
    if piece == OFF_PIECE:
        return off_term, 0.0
    joint = piece // 2
    sign = 1.0 if piece % 2 == 0 else -1.0
    return sign * p[joint] - k[HALF + 1 + joint], sign * p[3 + joint]


@njit(**JIT)
def _score(k, p, off_term):
    """(score, its slope, active piece) at a point: the upper envelope of the pieces."""
    best, slope, active = off_term, 0.0, OFF_PIECE
    for joint in range(3):
        dev, dt = p[joint], p[3 + joint]
        val = abs(dev) - k[HALF + 1 + joint]
        if val > best:
            best, slope, active = val, (dt if dev >= 0.0 else -dt), 2 * joint + (0 if dev >= 0.0 else 1)
    if p[6] > best:
        best, slope, active = p[6], p[7], REACH_PIECE
    return best, slope, active + (OUTSIDE if p[8] > 0.0 else 0)


@njit(**JIT)
def _refine(k, u, v, e, off_term, a, pa, b, pb):
    """A minimum of the score in [a, b], whose slope is negative at a and positive at b.
    Returns (pitch, score, the pieces active at the final bracket's ends)."""
    sa, da, ia = _score(k, pa, off_term)
    sb, db, ib = _score(k, pb, off_term)
    best_g, best_s = (a, sa) if sa <= sb else (b, sb)
    x, px = (a, pa) if sa <= sb else (b, pb)
    last_side = 0  # which end the last step replaced: -1 a, +1 b (for the Illinois rule)
    for _ in range(MAX_REFINE):
        crossing = ia != ib and (ia >= OUTSIDE) == (ib >= OUTSIDE)
        if (ia >= OUTSIDE) != (ib >= OUTSIDE):
            # One end in the annulus, one out: the pieces change there (and the elbow's slope
            # is unbounded at its edge), so no model spans the bracket: bisect.
            trial = 0.5 * (a + b)
        elif crossing:  # Newton on the crossing of the two pieces active at the ends, from x
            va, dva = _piece(k, px, off_term, ia)
            vb, dvb = _piece(k, px, off_term, ib)
            den = dva - dvb
            trial = x - (va - vb) / den if den != 0.0 else 0.5 * (a + b)
        else:  # one smooth piece: secant on its slope
            trial = a - da * (b - a) / (db - da) if db != da else 0.5 * (a + b)
        if abs(trial - x) <= STEP_TOL_RAD:
            break  # converged (x may be the bracket's end: no bisection then)
        if not (a < trial < b):
            trial = 0.5 * (a + b)
        pt = _point(k, u, v, e, trial)
        st, dt, it = _score(k, pt, off_term)
        if st < best_s or (st == best_s and trial < best_g):
            best_g, best_s = trial, st
        step = abs(trial - x)
        x, px = trial, pt
        if crossing:
            # At (or near) the crossing both pieces falling means the minimum lies beyond it,
            # on the right-hand piece alone; both rising, before it, on the left-hand one.
            slope_a, slope_b = _piece(k, pt, off_term, ia)[1], _piece(k, pt, off_term, ib)[1]
            if slope_a < 0.0 and slope_b < 0.0:
                a, pa, sa, da, ia = trial, pt, st, slope_b, ib
                continue
            if slope_a > 0.0 and slope_b > 0.0:
                b, pb, sb, db, ib = trial, pt, st, slope_a, ia
                continue
        side = -1 if dt < 0.0 else 1
        if dt < 0.0:
            a, pa, sa, da, ia = trial, pt, st, dt, it
        elif dt > 0.0:
            b, pb, sb, db, ib = trial, pt, st, dt, it
        else:
            break  # flat: the off-plane term, or an exact stationary point
        if side == last_side and ia == ib:  # Illinois: the secant would creep from one side
            if side < 0:
                db *= 0.5
            else:
                da *= 0.5
        last_side = side
        if step <= STEP_TOL_RAD or b - a <= STEP_TOL_RAD:
            break
    return best_g, best_s, ia, ib


@njit(**JIT)
def _refine_all(k, u, v, e, off_term, a, pa, ia, b, pb, ib):
    """_refine, then the kinks it may have stepped over: when a third piece was active at
    an end of [a, b], the crossing of that piece with the minimum's own may be a second
    local minimum (a margin peaking between two kinks). Returns the best (pitch, score)."""
    g, best, fa, fb = _refine(k, u, v, e, off_term, a, pa, b, pb)
    if ia != fa and ia != fb and (ia >= OUTSIDE) == (fa >= OUTSIDE) and a < g:
        cg, cs = _crossing(k, u, v, e, off_term, a, pa, g, _point(k, u, v, e, g), ia, fa)
        if cs < best:
            g, best = cg, cs
    if ib != fb and ib != fa and (ib >= OUTSIDE) == (fb >= OUTSIDE) and g < b:
        cg, cs = _crossing(k, u, v, e, off_term, g, _point(k, u, v, e, g), b, pb, fb, ib)
        if cs < best:
            g, best = cg, cs
    return g, best


@njit(**JIT)
def _hidden_kink(k, prev, cur, i_prev, i_cur, d_prev, d_cur, off_term):
    """Whether an interval whose end slopes do not change sign from - to + may still hold a
    local minimum: where the piece active at its start, falling by its end, meets the one
    active at its end, rising (a margin peaking inside the interval, then crossing another),
    or the mirror case. Needs both ends on the same side of the annulus' edge."""
    if i_prev == i_cur or (i_prev >= OUTSIDE) != (i_cur >= OUTSIDE):
        return False
    if d_prev >= 0.0 and d_cur > 0.0:
        return _piece(k, cur, off_term, i_prev)[1] < 0.0
    if d_prev < 0.0 and d_cur <= 0.0:
        return _piece(k, prev, off_term, i_cur)[1] > 0.0
    return False


@njit(**JIT)
def _crossing(k, u, v, e, off_term, a, pa, b, pb, p, q):
    """The pitch in [a, b] where piece p (above at a) meets piece q (above at b), by Newton
    on their difference kept inside a shrinking bracket; returns (pitch, score there)."""
    x, px = a, pa
    for _ in range(MAX_REFINE):
        vp, dp = _piece(k, px, off_term, p)
        vq, dq = _piece(k, px, off_term, q)
        diff, slope = vp - vq, dp - dq
        if diff > 0.0:
            a = x
        else:
            b = x
        trial = x - diff / slope if slope != 0.0 else 0.5 * (a + b)
        if abs(trial - x) <= STEP_TOL_RAD or b - a <= STEP_TOL_RAD:
            break  # converged (the bracket's end may be x itself: no bisection then)
        if not (a < trial < b):
            trial = 0.5 * (a + b)
        x, px = trial, _point(k, u, v, e, trial)
    return x, _score(k, px, off_term)[0]


@njit(**JIT)
def _store_point(buf, j, g, p):
    base = j * SCAN_SLOT
    buf[base] = g
    buf[base + 1], buf[base + 2], buf[base + 3], buf[base + 4], buf[base + 5] = p[0], p[1], p[2], p[3], p[4]
    buf[base + 6], buf[base + 7], buf[base + 8], buf[base + 9] = p[5], p[6], p[7], p[8]


@njit(**JIT)
def _load_point(buf, j):
    """(pitch, _point tuple) of scan point j."""
    b = j * SCAN_SLOT
    return buf[b], (buf[b + 1], buf[b + 2], buf[b + 3], buf[b + 4], buf[b + 5], buf[b + 6], buf[b + 7],
                    buf[b + 8], buf[b + 9])


@njit(**JIT)
def _scan(k, u, v, e, off_term, a, b, n, warp, best_g, best_s, buf):
    """Scan [a, b] at n pitches and refine every local minimum the slopes reveal; returns the
    best (pitch, score) of those and of (best_g, best_s). With warp, the pitches crowd
    towards both ends as (1 - cos) does: at the annulus' edge the elbow moves as the square
    root of the pitch, and in the warped parameter its speed is bounded.

    The points are computed first, into buf (n <= SCAN_BUFFER_POINTS), then judged: the
    points do not depend on one another, so the CPU overlaps their transcendental calls
    (computed amid the judging's branches, each point cost its full latency)."""
    # cos(pi j / (n - 1)) of the warp by a rotation recurrence (one cos and sin per scan,
    # not per point; its rounding, ~n ulp, only moves the scan's points)
    step_c, step_s = math.cos(PI / (n - 1)), math.sin(PI / (n - 1))
    rot_c, rot_s = 1.0, 0.0
    for j in range(n):
        frac = 0.5 * (1.0 - rot_c) if warp else j / (n - 1)
        g = a + (b - a) * frac if j < n - 1 else b
        _store_point(buf, j, g, _point(k, u, v, e, g))
        rot_c, rot_s = rot_c * step_c - rot_s * step_s, rot_s * step_c + rot_c * step_s
    g_prev, prev = _load_point(buf, 0)
    s_prev, d_prev, i_prev = _score(k, prev, off_term)
    if s_prev < best_s:
        best_g, best_s = g_prev, s_prev
    for j in range(1, n):
        g, cur = _load_point(buf, j)
        s_cur, d_cur, i_cur = _score(k, cur, off_term)
        if s_cur < best_s:
            best_g, best_s = g, s_cur
        if d_prev < 0.0 and d_cur > 0.0:  # every local minimum is refined: no estimate of
            # its depth is safe (a joint's margin can plunge at the annulus' edge)
            rg, rs = _refine_all(k, u, v, e, off_term, g_prev, prev, i_prev, g, cur, i_cur)
        elif _hidden_kink(k, prev, cur, i_prev, i_cur, d_prev, d_cur, off_term):
            rg, rs = _crossing(k, u, v, e, off_term, g_prev, prev, g, cur, i_prev, i_cur)
        else:
            rg, rs = g, np.inf
        if rs < best_s:
            best_g, best_s = rg, rs
        prev, s_prev, d_prev, i_prev, g_prev = cur, s_cur, d_cur, i_cur, g
    return best_g, best_s


@njit(**JIT)
def _arc_scan(k, u, v, e, off_term, lo, hi, best_g, best_s, buf):
    """_scan over every copy (mod 2 pi) of the pitch arc [lo, hi] inside [G_LO, G_HI]."""
    g_lo, g_hi = k[G_LO], k[G_HI]
    shift = math.ceil((g_lo - hi) / TWO_PI) * TWO_PI
    while lo + shift < g_hi:
        # Just inside the annulus' edge, where the elbow's slope (unbounded at the edge, and
        # nought past it) tells whether the score falls towards it.
        a, b = max(lo + shift + EDGE_IN_RAD, g_lo), min(hi + shift - EDGE_IN_RAD, g_hi)
        if b > a:
            # an arc is at most 2 pi long: n <= 8 pi + 2 < SCAN_BUFFER_POINTS, the min a guard
            n = max(ARC_MIN_POINTS, int(math.ceil(ARC_POINTS_PER_RAD * (b - a))) + 1)
            n = min(n, SCAN_BUFFER_POINTS)
            best_g, best_s = _scan(k, u, v, e, off_term, a, b, n, True, best_g, best_s, buf)
        shift += TWO_PI
    return best_g, best_s


@njit(**JIT)
def search_pitch(k, u, v, e, off_term, buf):
    """The pitch minimising one branch's score over [G_LO, G_HI]: (pitch, score).

    An in-limit solution has its wrist inside the 2-link annulus, and the wrist circles the
    target at L4 as the pitch turns: the pitches that keep it inside are closed-form arcs
    (|wrist|^2 = r^2 + L4^2 - 2 r L4 cos(pitch - psi)), each scanned on its own. Where no
    arc holds a solution inside the limits (the target is unreachable), the whole range is
    scanned too, as the nearest-point search starts from its best."""
    l2, l3, l4 = k[L2], k[L3], k[L4]
    r = math.hypot(u, v)
    psi = math.atan2(v, u)
    best_g, best_s = k[G_LO], np.inf
    if r > 0.0:
        c_out = (r * r + l4 * l4 - (l2 + l3) ** 2) / (2.0 * l4 * r)  # |wrist| <= L2 + L3
        c_in = (r * r + l4 * l4 - (l2 - l3) ** 2) / (2.0 * l4 * r)  # |wrist| >= |L2 - L3|
        # inside <=> c_out <= cos(pitch - psi) <= c_in <=> inner <= |pitch - psi| <= outer
        outer = math.acos(min(max(c_out, -1.0), 1.0))
        inner = math.acos(min(max(c_in, -1.0), 1.0))
        if c_out <= 1.0 and c_in >= -1.0 and inner < outer:
            if inner == 0.0:  # one arc through psi (or the whole circle)
                best_g, best_s = _arc_scan(k, u, v, e, off_term, psi - outer, psi + outer, best_g, best_s, buf)
            elif outer == PI:  # one arc through psi + pi
                best_g, best_s = _arc_scan(k, u, v, e, off_term, psi + inner, psi + TWO_PI - inner, best_g, best_s, buf)
            else:
                best_g, best_s = _arc_scan(k, u, v, e, off_term, psi + inner, psi + outer, best_g, best_s, buf)
                best_g, best_s = _arc_scan(k, u, v, e, off_term, psi - outer, psi - inner, best_g, best_s, buf)
    if not best_s < 0.0:
        best_g, best_s = _scan(k, u, v, e, off_term, k[G_LO], k[G_HI], SCAN_POINTS, False, best_g, best_s, buf)
    return best_g, best_s


@njit(**JIT)
def _planar(k, u, v, e, g):
    """Closed-form planar solve at a pitch: DH angles t2, t3, t4, each the equivalent angle
    nearest the middle of its range (as ik_analytic's numpy _planar)."""
    l2, l3, l4 = k[L2], k[L3], k[L4]
    wu = u - l4 * math.cos(g)
    wv = v - l4 * math.sin(g)
    dist = math.hypot(wu, wv)
    cos3 = min(max((dist * dist - l2 * l2 - l3 * l3) / (2.0 * l2 * l3), -1.0), 1.0)
    t3 = e * math.acos(cos3)
    t2 = math.atan2(wv, wu) - math.atan2(l3 * math.sin(t3), l2 + l3 * math.cos(t3))
    t2 = k[MID + 1] + _wrap(t2 - k[MID + 1])
    t3 = k[MID + 2] + _wrap(t3 - k[MID + 2])
    t4 = k[MID + 3] + _wrap(g - t2 - t3 - k[MID + 3])
    return t2, t3, t4


@njit(**JIT)
def _branch_score(k, u, v, e, off_term, g):
    return _score(k, _point(k, u, v, e, g), off_term)[0]


@njit(**JIT)
def solve_one(k, x, y, z, pitch, has_pitch, work, scan):
    """Best DH angles over the 4 (yaw, elbow) branches into work[0:4]; returns the score.
    Branch order and tie rule as the numpy solver: yaw towards the target first, elbow +1
    first; the branch with the lowest score bound is searched first, then every branch whose
    bound does not exceed the best score found. work: scratch of WORK_SIZE floats, scan: of
    SCAN_BUFFER_POINTS * SCAN_SLOT (_scan's points)."""
    phi = math.atan2(y, x)
    centre = 0.5 * (k[YAW_LO] + k[YAW_HI])
    # work[W_... + j]: branch j's facts (indexed, not sliced: a view costs two atomic
    # reference counts)
    v = (z - k[D1]) * k[UP]
    for j in range(4):
        if j % 2 == 0:  # a yaw branch: towards the target, then away (the tip behind the base)
            yaw = min(max(centre + _wrap(phi + (j // 2) * PI - centre), k[YAW_LO]), k[YAW_HI])
            c, s = math.cos(yaw), math.sin(yaw)
            u = c * x + s * y - k[A1]
            off = abs(-s * x + c * y)
            off_bound = off * k[SCALE] if off > OFF_PLANE_TOL_M else -np.inf
        work[W_YAW + j], work[W_U + j], work[W_OFF + j] = yaw, u, off_bound
        work[W_BOUND + j] = max(off_bound, k[BOUND_ELBOW_UP] if j % 2 == 0 else k[BOUND_ELBOW_DOWN])
        work[W_SCORE + j], work[W_PITCH + j] = np.inf, 0.0
    if has_pitch:
        for j in range(4):
            work[W_PITCH + j] = pitch * k[UP]
            work[W_SCORE + j] = _branch_score(k, work[W_U + j], v, _elbow(j), work[W_OFF + j], work[W_PITCH + j])
    else:
        first = _argmin4(work, W_BOUND)
        work[W_PITCH + first], work[W_SCORE + first] = search_pitch(k, work[W_U + first], v, _elbow(first), work[W_OFF + first], scan)
        for j in range(4):
            if j != first and work[W_BOUND + j] <= work[W_SCORE + first]:
                work[W_PITCH + j], work[W_SCORE + j] = search_pitch(k, work[W_U + j], v, _elbow(j), work[W_OFF + j], scan)
    best = _argmin4(work, W_SCORE)
    t2, t3, t4 = _planar(k, work[W_U + best], v, _elbow(best), work[W_PITCH + best])
    work[0], work[1], work[2], work[3] = work[W_YAW + best], t2, t3, t4
    return work[W_SCORE + best]


@njit(**JIT)
def _argmin4(work, start):
    """np.argmin of work[start : start + 4] (the first of equal values)."""
    best = 0
    for j in range(1, 4):
        if work[start + j] < work[start + best]:
            best = j
    return best


@njit(**JIT)
def _elbow(branch):
    """Elbow sign of a branch: +1 for branches 0 and 2, -1 for 1 and 3."""
    return 1.0 if branch % 2 == 0 else -1.0


@njit(**JIT)
def fk_tip(k, q, tip, row):
    """Standard DH chain Rz(theta) Tz(d) Tx(a) Rx(alpha), as Arm.fk, of joints q[row] into
    tip[row] (a row index, not a view: a view costs two atomic reference counts)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    for j in range(4):
        base = DH + 5 * j
        th = q[row, j] + k[base]
        d, a, ca, sa = k[base + 1], k[base + 2], k[base + 3], k[base + 4]
        ct, st = math.cos(th), math.sin(th)
        # local columns: x = (ct, st, 0), y = (-st ca, ct ca, sa), z = (st sa, -ct sa, ca)
        lx, ly, lz = a * ct, a * st, d
        px, py, pz = (r00 * lx + r01 * ly + r02 * lz + px, r10 * lx + r11 * ly + r12 * lz + py,
                      r20 * lx + r21 * ly + r22 * lz + pz)
        n00, n10, n20 = r00 * ct + r01 * st, r10 * ct + r11 * st, r20 * ct + r21 * st
        n01 = -r00 * st * ca + r01 * ct * ca + r02 * sa
        n11 = -r10 * st * ca + r11 * ct * ca + r12 * sa
        n21 = -r20 * st * ca + r21 * ct * ca + r22 * sa
        n02 = r00 * st * sa - r01 * ct * sa + r02 * ca
        n12 = r10 * st * sa - r11 * ct * sa + r12 * ca
        n22 = r20 * st * sa - r21 * ct * sa + r22 * ca
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = n00, n01, n02, n10, n11, n12, n20, n21, n22
    tip[row, 0], tip[row, 1], tip[row, 2] = px, py, pz


@njit(**JIT)
def _solve_row(k, targets, pitch, has_pitch, row, q, tip, error, reachable, work, scan):
    p = pitch[row] if has_pitch else 0.0
    solve_one(k, targets[row, 0], targets[row, 1], targets[row, 2], p, has_pitch, work, scan)
    for j in range(4):
        q[row, j] = min(max(work[j] - k[OFFSET + j], k[LOWER + j]), k[UPPER + j])
    fk_tip(k, q, tip, row)
    dx, dy, dz = tip[row, 0] - targets[row, 0], tip[row, 1] - targets[row, 1], tip[row, 2] - targets[row, 2]
    error[row] = math.sqrt(dx * dx + dy * dy + dz * dz)
    reachable[row] = error[row] < k[REACH_TOL]  # the joints are inside their limits: clipped


@njit(**JIT)
def _outputs(targets):
    """Joints (n, 4), tips (n, 3), tip errors (n,), reachable (n,), within limits (n,: all
    True, the joints being clipped into them), and whether every target is finite."""
    n = targets.shape[0]
    finite = True
    for row in range(n):
        for c in range(3):
            finite &= math.isfinite(targets[row, c])
    out = (np.empty((n, 4)), np.empty((n, 3)), np.empty(n), np.empty(n, dtype=np.bool_),
           np.ones(n, dtype=np.bool_))
    return out, finite


@njit(**JIT)
def solve_serial(k, targets, pitch, has_pitch):
    """(joints, tips, tip errors, reachable, within limits, how many are unreachable), one
    target after another; nothing is solved, and the count is -1, when a target is not finite."""
    (q, tip, error, reachable, inside), finite = _outputs(targets)
    if not finite:
        return q, tip, error, reachable, inside, -1
    work, scan = np.empty(WORK_SIZE), np.empty(SCAN_BUFFER_POINTS * SCAN_SLOT)
    for row in range(targets.shape[0]):
        _solve_row(k, targets, pitch, has_pitch, row, q, tip, error, reachable, work, scan)
    return q, tip, error, reachable, inside, targets.shape[0] - np.count_nonzero(reachable)


@njit(parallel=True, **JIT)
def solve_parallel(k, targets, pitch, has_pitch):
    """solve_serial, the targets shared among numba's threads."""
    (q, tip, error, reachable, inside), finite = _outputs(targets)
    if not finite:
        return q, tip, error, reachable, inside, -1
    n = targets.shape[0]
    chunks = min(n, PARALLEL_CHUNKS)
    for chunk in prange(chunks):  # one scratch per chunk of rows, not per row
        work, scan = np.empty(WORK_SIZE), np.empty(SCAN_BUFFER_POINTS * SCAN_SLOT)
        for row in range(chunk * n // chunks, (chunk + 1) * n // chunks):
            _solve_row(k, targets, pitch, has_pitch, row, q, tip, error, reachable, work, scan)
    return q, tip, error, reachable, inside, targets.shape[0] - np.count_nonzero(reachable)
