"""Generate the kernels of the paper's feedback formulation with every small matrix product
written out in scalars, one kernel per state layout (4 states / 2 INS, 5 / 3): the filter
(baroins_cli/core/_kf_unrolled.py: ``loop3`` runs on it, and the tests hold it to the engine)
and, for the filter-peer benchmark only, its RTS smoother and P^- recomputation
(benchmarks/_kf_smoother.py).

    python tools/gen_kf_kernels.py filter > baroins_cli/core/_kf_unrolled.py
    python tools/gen_kf_kernels.py smoother > benchmarks/_kf_smoother.py

Why: generic loops over (nx, nx) arrays (the kernels before these) keep P, Phi, Q, T in small heap
arrays that LLVM cannot keep in registers (they may alias the outputs), and the loops over the
block-diagonal structure do not unroll.  Written out, P lives in registers, the zeros and ones
of Phi vanish, symmetric products are formed once, and Phi/Q come from a small table keyed by
dt (bitwise: the same dt gives the same (Phi, Q) as computing it again).  The filter's
arithmetic is that of the loops (same formulas: Joseph form, symmetrised P); the smoother
factors P^- by LDL^T (no square roots) where the loops used Cholesky, and both recompute P^-
from P^+ instead of storing it.  The results match the plain reference (tests/feedback_reference.py) to
1e-9 m as before: tests/test_kalman.py and tests/test_kf_kernels.py check it, and the latter
that the committed modules are this generator's output.

Inputs are packed (core/_kf_prims.py): the arrays in a FeedbackInputs / SmootherInputs record,
the scalars in one parameter vector (``FB_*`` / ``SM_*`` indices), the outputs in a
FeedbackOutputs record.  The fault policy (gate, re-anchoring, ground effect) is the engine's
alone (estimate/engine.py); the feedback formulation takes every update the caller allows.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # run from a checkout
from baroins_cli.core.status import Status  # noqa: E402

LAYOUTS = ((4, 2), (5, 3))   # (n states, n INS states)
NSLOT = 16                   # (Phi, Q) table entries (distinct dt values kept)


def phi(nx, ni, r, c):
    """Symbolic Phi entry: None for a structural zero, '1' for a one, else a variable name."""
    if (r < ni) != (c < ni):
        return None
    if r < ni:
        if r == c:
            return "1"
        if c < r:
            return None
        return f"f{r}{c}"
    return f"b{r - ni}{c - ni}"


def q(nx, ni, r, c):
    if (r < ni) != (c < ni):
        return None
    r, c = min(r, c), max(r, c)
    if r < ni:
        return f"qi{r}{c}"
    return f"qb{r - ni}{c - ni}"


def sym(prefix, r, c):
    r, c = min(r, c), max(r, c)
    return f"{prefix}{r}{c}"


def mul(a, b):
    if a == "1":
        return b
    if b == "1":
        return a
    return f"{a} * {b}"


def phi_vars(nx, ni):
    """(r, c, name) of every Phi entry that is a variable (not a structural zero or one)."""
    return [(r, c, phi(nx, ni, r, c)) for r in range(nx) for c in range(nx)
            if phi(nx, ni, r, c) not in (None, "1")]


def q_vars(nx, ni):
    """(r, c, name) of every nonzero Q entry of the upper triangle."""
    return [(r, c, q(nx, ni, r, c)) for r in range(nx) for c in range(r, nx)
            if q(nx, ni, r, c) is not None]


def lines_phi_load(nx, ni, ind):
    """Load the scalars of slot s of the (Phi, Q) table."""
    return [ind + f"{p} = PhiT[s, {r}, {c}]" for r, c, p in phi_vars(nx, ni)]


def lines_q_load(nx, ni, ind):
    return [ind + f"{x} = QT[s, {r}, {c}]" for r, c, x in q_vars(nx, ni)]


def lines_phi_times(nx, ni, src, out):
    """out = Phi S, all n x n entries (S symmetric, names src..)."""
    res = []
    for r in range(nx):
        for c in range(nx):
            terms = [mul(phi(nx, ni, r, k), sym(src, k, c)) for k in range(nx)
                     if phi(nx, ni, r, k) is not None]
            res.append(f"{out}{r}{c} = " + " + ".join(terms))
    return res


def lines_times_phit_plus_q(nx, ni, src, out):
    """out = T Phi^T + Q, the upper triangle (T full, names src..)."""
    res = []
    for r in range(nx):
        for c in range(r, nx):
            terms = [mul(f"{src}{r}{k}", phi(nx, ni, c, k)) for k in range(nx)
                     if phi(nx, ni, c, k) is not None]
            qq = q(nx, ni, r, c)
            sm = " + ".join(terms)
            res.append(f"{out}{r}{c} = " + (f"{qq} + ({sm})" if qq else sm))
    return res


def lines_predict(nx, ni, ind):
    """T = Phi P (P symmetric, names p..), Pm = T Phi^T + Q (upper triangle, names m..)."""
    return [ind + x for x in lines_phi_times(nx, ni, "p", "t")
            + lines_times_phit_plus_q(nx, ni, "t", "m")]


def lines_pm_from_b(nx, ni, out, idx):
    """P^- = B Phi^T + Q (+ qx) with B = Phi P^+ (names pb..), as the filter forms it."""
    return lines_times_phit_plus_q(nx, ni, "pb", out) + [
        "if has_qx:",
        f"    {out}00 += qx[{idx}, 0]",
        f"    {out}01 += qx[{idx}, 1]",
        f"    {out}11 += qx[{idx}, 2]"]


def lines_hp(nx, ni, ind):
    return [ind + f"hp{c} = {sym('m', 0, c)} - {sym('m', ni, c)}" for c in range(nx)]


def lines_joseph(nx, ni, ind):
    """Joseph form with gain k.., M = (I - K H) Pm; P = M (I - K H)^T + R K K^T, symmetrised."""
    out = []
    for r in range(nx):
        for c in range(nx):
            out.append(f"t{r}{c} = {sym('m', r, c)} - kg{r} * hp{c}")
    for r in range(nx):
        out.append(f"mh{r} = t{r}0 - t{r}{ni}")
    for r in range(nx):
        for c in range(r, nx):
            if r == c:   # the two halves are the same number: 0.5 (a + a) == a exactly
                out.append(f"p{r}{r} = t{r}{r} - mh{r} * kg{r} + Rj * kg{r} * kg{r}")
                continue
            out.append(f"p{r}{c} = 0.5 * ((t{r}{c} - mh{r} * kg{c} + Rj * kg{r} * kg{c}) + "
                       f"(t{c}{r} - mh{c} * kg{r} + Rj * kg{c} * kg{r}))")
    return [ind + x for x in out]


def lines_store_sym(prefix, arr, idx, nx, ind):
    out = []
    for r in range(nx):
        for c in range(nx):
            out.append(f"{arr}[{idx}, {r}, {c}] = {sym(prefix, r, c)}")
    return [ind + x for x in out]


def ui(r, c, nx):
    """Column of (r, c) in the packed upper triangle (row by row): P_upper[:, ui] = P[:, r, c]."""
    r, c = min(r, c), max(r, c)
    return r * nx - r * (r - 1) // 2 + (c - r)


def lines_store_packed(prefix, arr, idx, nx, ind):
    return [ind + f"{arr}[{idx}, {ui(r, c, nx)}] = {prefix}{r}{c}"
            for r in range(nx) for c in range(r, nx)]


def lines_load_packed(prefix, arr, idx, nx, ind):
    return [ind + f"{prefix}{r}{c} = {arr}[{idx}, {ui(r, c, nx)}]"
            for r in range(nx) for c in range(r, nx)]


def lines_store_modes(prefix, arr, idx, nx):
    """Store a symmetric matrix by the smoother's output mode (full / diagonal / packed)."""
    out = ["if mode == 0:"] + lines_store_sym(prefix, arr, idx, nx, "    ")
    out += ["elif mode == 1:"] + [f"    {arr}[{idx}, {r}, 0] = {prefix}{r}{r}" for r in range(nx)]
    out += ["else:"] + [f"    {arr}[{idx}, {ui(r, c, nx)}, 0] = {prefix}{r}{c}"
                        for r in range(nx) for c in range(r, nx)]
    return out


def lines_load_sym(prefix, arr, idx, nx, ind):
    return [ind + f"{prefix}{r}{c} = {arr}[{idx}, {r}, {c}]"
            for r in range(nx) for c in range(r, nx)]


def lines_table(nx, ni, ind, dtname, with_q):
    """Look dt up in the (Phi, Q) table (compute and store on a miss), load the scalars."""
    body = [
        f"if {dtname} != dt_last:",
        "    s = -1",
        "    for u in range(nfill):",
        f"        if dts[u] == {dtname}:",
        "            s = u",
        "            break",
        "    if s < 0:",
        "        s = nxt_slot",
        f"        nxt_slot = (nxt_slot + 1) % {NSLOT}",
        f"        if nfill < {NSLOT}:",
        "            nfill += 1",
        f"        _phi_q({dtname}, NX, NI, (A, Sb, beta, omega, alpha2), Pinf, PhiT[s], QT[s])",
        f"        dts[s] = {dtname}",
    ]
    body += lines_phi_load(nx, ni, "    ")
    if with_q:
        body += lines_q_load(nx, ni, "    ")
    body.append(f"    dt_last = {dtname}")
    return [ind + x for x in body]


FILTER_TEMPLATE = '''
@njit(cache=True, fastmath=_FASTMATH)
def kf{nx}(inp, par, P0, Pinf, out):
    """Feedback filter, {nx} states ({ni} INS): see fusion.py and run_filter.  ``inp`` a
    FeedbackInputs, ``par`` the FB_* vector, ``out`` a FeedbackOutputs.  P^- is not stored
    (the benchmark's smoother recomputes it from P^+ of the epoch before)."""
    t_imu, a1, a2, tau, zb, allow, qx = inp
    Xp, Xf, Pf, Kout, nu_out, S_out, status, h_free, R_out = out
    ext = par[FB_EXT]
    A = par[FB_A]
    Sb = par[FB_SB]
    beta = par[FB_BETA]
    omega = par[FB_OMEGA]
    alpha2 = par[FB_ALPHA2]
    R = par[FB_R]
    g0 = par[FB_G0]
    c1 = par[FB_C1]
    c2 = par[FB_C2]
    gconst = par[FB_GCONST]
    fixed = par[FB_FIXED]
    k1 = par[FB_K1]
    k2 = par[FB_K2]
    k3 = par[FB_K3]
    v0 = par[FB_V0]
    has_qx = par[FB_HAS_QX] != 0.0
    NX = {nx}
    NI = {ni}
    n = t_imu.shape[0]
    m = tau.shape[0]
{init_zero}
    # locate tau[0] in the IMU clock: t_imu[i] <= tau[0] <= t_imu[i+1]
    i = 0
    while i + 2 < n and t_imu[i + 1] <= tau[0]:
        i += 1
    t_cur = tau[0]
    w = (t_cur - t_imu[i]) / (t_imu[i + 1] - t_imu[i])
    f_cur = a1[i] + (a1[i + 1] - a1[i]) * w
    bhat = 0.0
    if ext == 0:
        h = zb[0]
        v = v0
        hfr = h
        vfr = v
        ch = 0.0
        cv = 0.0
    else:
        ch = f_cur - zb[0]
        cv = 0.0
        h = zb[0]
        v = a2[i] + (a2[i + 1] - a2[i]) * w
        hfr = f_cur
        vfr = v
{load_p0}
{store_p0}
    Xf[0, 0] = h
    Xf[0, 1] = v
    Xp[0, 0] = h
    Xp[0, 1] = v
    for r in range(2, NX):
        Xf[0, r] = 0.0
        Xp[0, r] = 0.0
    h_free[0] = hfr
    status[0] = OK
    nu_out[0] = np.nan
    S_out[0] = np.nan
    R_out[0] = np.nan
    for r in range(NX):
        Kout[0, r] = np.nan
    # the baro part of the error state (the INS part is zero after every reset)
    xb0 = 0.0
    xb1 = 0.0
    for j in range(1, m):
        tj = tau[j]
        dtj = tj - tau[j - 1]
        # ---- INS from t_cur to tj
        if ext == 0:
            while True:
                while i + 2 < n and t_imu[i + 1] <= t_cur:
                    i += 1
                if t_imu[i + 1] < tj and i + 2 < n:
                    tn = t_imu[i + 1]
                    fn = a1[i + 1]
                    dt = tn - t_cur
                    h, v = _ins_step(h, v, f_cur, fn, dt, bhat, g0, c1, c2, gconst)
                    hfr, vfr = _ins_step(hfr, vfr, f_cur, fn, dt, 0.0, g0, c1, c2, gconst)
                    t_cur = tn
                    f_cur = fn
                    i += 1
                else:
                    w = (tj - t_imu[i]) / (t_imu[i + 1] - t_imu[i])
                    fn = a1[i] + (a1[i + 1] - a1[i]) * w
                    dt = tj - t_cur
                    h, v = _ins_step(h, v, f_cur, fn, dt, bhat, g0, c1, c2, gconst)
                    hfr, vfr = _ins_step(hfr, vfr, f_cur, fn, dt, 0.0, g0, c1, c2, gconst)
                    t_cur = tj
                    f_cur = fn
                    break
        else:
            while i + 2 < n and t_imu[i + 1] < tj:
                i += 1
            w = (tj - t_imu[i]) / (t_imu[i + 1] - t_imu[i])
            he = a1[i] + (a1[i + 1] - a1[i]) * w
            ve = a2[i] + (a2[i + 1] - a2[i]) * w
            ch += cv * dtj + 0.5 * bhat * dtj * dtj
            cv += bhat * dtj
            h = he - ch
            v = ve - cv
            hfr = he
            t_cur = tj
        h_free[j] = hfr
        # ---- predict: (Phi, Q) for dtj from the table
{table}
{predict}
        # extra INS process noise (IMU gaps: unknown acceleration over the missing time)
        if has_qx:
            m00 += qx[j, 0]
            m01 += qx[j, 1]
            m11 += qx[j, 2]
        # baro part of x^- (its INS part is zero)
        xm0 = b00 * xb0 + b01 * xb1
        xm1 = b10 * xb0 + b11 * xb1
        Xp[j, 0] = h
        Xp[j, 1] = v
{xp_bias}
        Xp[j, NI] = xm0
        Xp[j, NI + 1] = xm1
        # ---- update (every one the caller allows: the fault policy is the engine's)
        z = h - zb[j]
        nu = z + xm0
{hp}
        Rj = R
        S = hp0 - hp{ni} + Rj
        nu_out[j] = nu
        S_out[j] = S
        R_out[j] = Rj
        if allow[j]:
            status[j] = OK
{gain}
{kout}
            # ---- reset (feedback): the INS-group estimates move into the nominal
            h -= kg0 * nu
            v -= kg1 * nu
            if ext == 1:
                ch += kg0 * nu
                cv += kg1 * nu
{bias_reset}
            xb0 = xm0 + kg{ni} * nu
            xb1 = xm1 + kg{ni1} * nu
{joseph}
        else:
            status[j] = REJECTED
            for r in range(NX):
                Kout[j, r] = np.nan
            xb0 = xm0
            xb1 = xm1
{p_eq_m}
        Xf[j, 0] = h
        Xf[j, 1] = v
{xf_bias}
        Xf[j, NI] = xb0
        Xf[j, NI + 1] = xb1
{store_pf}
'''

RTS_TEMPLATE = '''
@njit(cache=True, fastmath=_FASTMATH)
def rts{nx}(tr, par, Pinf, Xs, Ps, mode):
    """RTS smoother, {nx} states ({ni} INS): see feedback_smoother.py.  ``tr`` a
    SmootherInputs, ``par`` the SM_* vector.  P^-_{{k+1}} is Pp[k + 1] when use_pp, else
    recomputed as the filter did: Phi P^+_k Phi^T + Q (+ qx).  mode 0: Ps is (m, n, n); 1:
    (m, n, 1), the diagonal; 2: (m, n (n + 1) / 2, 1), the upper triangle row by row."""
    t, Xf, Xp, Pf, Pp, qx = tr
{unpack}
    use_pp = par[SM_USE_PP] != 0.0
    NX = {nx}
    NI = {ni}
    m = t.shape[0]
'''


#: the smoother's and the P^- kernel's parameters, unpacked from the SM_* vector
SM_UNPACK = [f"{v} = par[SM_{k}]" for v, k in (("A", "A"), ("Sb", "SB"), ("beta", "BETA"),
                                              ("omega", "OMEGA"), ("alpha2", "ALPHA2"))]
SM_UNPACK.append("has_qx = par[SM_HAS_QX] != 0.0")


def _ind(lines, n):
    return "\n".join(" " * n + x for x in lines) if lines else " " * n + "pass"


def _zero_phi_q(nx, ni):
    """The (Phi, Q) table's state, and every Phi/Q scalar the table lookup assigns (in a
    branch) set to 0.0 before the loop: numba types a variable by its first assignment."""
    out = [f"PhiT = np.zeros(({NSLOT}, NX, NX))", f"QT = np.zeros(({NSLOT}, NX, NX))",
           f"dts = np.zeros({NSLOT})", "nfill = 0", "nxt_slot = 0", "dt_last = np.nan"]
    out += [f"{x} = 0.0" for _, _, x in phi_vars(nx, ni) + q_vars(nx, ni)]
    out.append("s = 0")
    return out


def gen_filter(nx, ni):
    init_zero = _zero_phi_q(nx, ni)
    if ni == 2:   # no fixed-gain model with 4 states
        gain = ["iS = 1.0 / S"] + [f"kg{r} = hp{r} * iS" for r in range(nx)]
    else:
        gain = ["if fixed == 0:", "    iS = 1.0 / S"]
        gain += [f"    kg{r} = hp{r} * iS" for r in range(nx)]
        gain += ["else:", "    kg0 = k1 * dtj", "    kg1 = k2 * dtj", "    kg2 = -k3 * dtj"]
        gain += [f"    kg{r} = 0.0" for r in range(3, nx)]
    joseph = lines_joseph(nx, ni, "")
    kout = [f"Kout[j, {r}] = kg{r}" for r in range(nx)]
    bias_reset = ["bhat -= kg2 * nu"] if ni == 3 else []
    p_eq_m = [f"p{r}{c} = m{r}{c}" for r in range(nx) for c in range(r, nx)]
    src = FILTER_TEMPLATE.format(
        nx=nx, ni=ni, ni1=ni + 1,
        init_zero=_ind(init_zero, 4),
        load_p0=_ind([f"p{r}{c} = P0[{r}, {c}]" for r in range(nx) for c in range(r, nx)], 4),
        store_p0=_ind(lines_store_packed("p", "Pf", 0, nx, ""), 4),
        table=_ind(lines_table(nx, ni, "", "dtj", True), 8),
        predict=_ind(lines_predict(nx, ni, ""), 8),
        xp_bias=_ind(["Xp[j, 2] = bhat"] if ni == 3 else [], 8),
        hp=_ind(lines_hp(nx, ni, ""), 8),
        gain=_ind(gain, 12),
        kout=_ind(kout, 12),
        bias_reset=_ind(bias_reset, 12),
        joseph=_ind(joseph, 12),
        p_eq_m=_ind(p_eq_m, 12),
        xf_bias=_ind(["Xf[j, 2] = bhat"] if ni == 3 else [], 8),
        store_pf=_ind(lines_store_packed("p", "Pf", "j", nx, ""), 8),
    )
    return src


def gen_rts(nx, ni):
    init_zero = _zero_phi_q(nx, ni)
    b = lines_b(nx, ni)
    # LDL^T of P^- (L unit lower, D diagonal): no square roots, one division per pivot --
    # as stable as Cholesky for a symmetric positive definite matrix, a shorter serial chain
    # (w_rc = l_rc d_c is kept as the numerator of l_rc)
    chol = []
    for c in range(nx):
        terms = "".join(f" - l{c}{k} * w{c}{k}" for k in range(c))
        chol.append(f"dg{c} = {sym('a', c, c)}{terms}")
        # a pivot lost to rounding (a singular P^-: the first-order baro model, omega = 0,
        # has a noise-free direction) is dropped: di = 0, the pseudo-inverse on that direction
        chol.append(f"di{c} = 1.0 / dg{c} if dg{c} > 1e-12 * {sym('a', c, c)} else 0.0")
        for r in range(c + 1, nx):
            terms = "".join(f" - l{r}{k} * w{c}{k}" for k in range(c))
            chol.append(f"w{r}{c} = {sym('a', r, c)}{terms}")
            chol.append(f"l{r}{c} = w{r}{c} * di{c}")
    solve = []
    for c in range(nx):
        for r in range(nx):
            terms = "".join(f" - l{r}{k} * y{c}{k}" for k in range(r))
            solve.append(f"y{c}{r} = pb{r}{c}{terms}" if terms else f"y{c}{r} = pb{r}{c}")
        for r in range(nx - 1, -1, -1):
            terms = "".join(f" - l{k}{r} * c{c}{k}" for k in range(r + 1, nx))
            solve.append(f"c{c}{r} = y{c}{r} * di{r}{terms}")
    xs = []
    for r in range(nx):
        d = f"(xs{r} - Xp[k + 1, {r}])"
        xs.append(f"d{r} = -{d}" if r < ni else f"d{r} = {d}")
    for r in range(nx):
        sm = " + ".join(f"c{r}{c} * d{c}" for c in range(nx))
        xs.append(f"xs{r} = Xf[k, {r}] - ({sm})" if r < ni else f"xs{r} = Xf[k, {r}] + ({sm})")
        xs.append(f"Xs[k, {r}] = xs{r}")
    ps = []
    for r in range(nx):
        for c in range(r, nx):
            ps.append(f"dd{r}{c} = s{r}{c} - a{r}{c}")
    for r in range(nx):
        for c in range(nx):
            ps.append(f"e{r}{c} = " + " + ".join(f"c{r}{k} * {sym('dd', k, c)}" for k in range(nx)))
    for r in range(nx):
        for c in range(r, nx):
            ps.append(f"s{r}{c} = pf{r}{c} + (" + " + ".join(f"e{r}{k} * c{c}{k}" for k in range(nx)) + ")")
    ps += lines_store_modes("s", "Ps", "k", nx)
    import re

    # the smoother gain C_k depends on the filter's output only, not on the backward recursion:
    # compute it one step ahead (software pipelining), so the serial LDL^T / solve chain of
    # step k - 1 overlaps the update of step k in the processor instead of waiting for it
    compute = ["dtk = t[k + 1] - t[k]"] + lines_table(nx, ni, "", "dtk", True)
    compute += ["# B = Phi Pf_k (Phi block diagonal)"] + lines_load_packed("pf", "Pf", "k", nx, "")
    compute += b + ["# P^-_{k+1}", "if use_pp:"]
    compute += lines_load_sym("a", "Pp", "k + 1", nx, "    ")
    compute += ["else:"] + ["    " + x for x in lines_pm_from_b(nx, ni, "a", "k + 1")]
    compute += ["# P^-_{k+1} = L D L^T"] + chol
    compute += ["# C^T = Pp^-1 B: C[c, :] solves L D L^T x = B[:, c]"] + solve
    carried = ([f"c{r}{c}" for r in range(nx) for c in range(nx)]
               + [f"a{r}{c}" for r in range(nx) for c in range(r, nx)]
               + [f"pf{r}{c}" for r in range(nx) for c in range(r, nx)])
    rotate = [f"k{x} = {x}" for x in carried]
    update = ["# X_s(k) = X_f(k) + S C S (X_s(k+1) - X_p(k+1)), S = diag(-1 (INS), 1 (baro))"]
    update += xs + ["# P_s(k) = P_f(k) + C (P_s(k+1) - P_p(k+1)) C^T"] + ps
    update = [re.sub(r"\b(c|a|pf)(\d\d)\b", r"k\1\2", x) for x in update]
    compute_next = [re.sub(r"\bk\b", "kn", x) for x in compute]
    init_zero += [f"k{x} = 0.0" for x in carried]
    body = [f"    {x}" for x in init_zero]
    body += ["    for r in range(NX):", "        Xs[m - 1, r] = Xf[m - 1, r]"]
    body += ["    " + x for x in lines_load_packed("s", "Pf", "m - 1", nx, "")]
    body += ["    " + x for x in lines_store_modes("s", "Ps", "m - 1", nx)]
    body += ["    " + x for x in [f"xs{r} = Xf[m - 1, {r}]" for r in range(nx)]]
    body += ["    if m < 2:", "        return", "    k = m - 2"]
    body += ["    " + x for x in compute + rotate]
    body += ["    for k in range(m - 2, -1, -1):", "        if k > 0:", "            kn = k - 1"]
    body += ["            " + x for x in compute_next]
    body += ["        " + x for x in update]
    body += ["        if k > 0:"] + ["            " + x for x in rotate]
    head = RTS_TEMPLATE.format(nx=nx, ni=ni, unpack=_ind(SM_UNPACK, 4))   # the body: below
    return head + "\n".join(body) + "\n"


PP_TEMPLATE = '''
@njit(cache=True, fastmath=_FASTMATH)
def pp{nx}(tr, par, Pinf, Pp):
    """P^- of every epoch from P^+ of the one before, as kf{nx} formed it (``tr`` a
    SmootherInputs, its Pp unused; ``par`` the SM_* vector)."""
    t, _, _, Pf, _, qx = tr
{unpack}
    NX = {nx}
    NI = {ni}
    m = t.shape[0]
{init_zero}
{pp0}
    for j in range(1, m):
        k = j - 1
        dtk = t[j] - t[k]
{table}
{load_f}
{b}
{recompute_a}
{store}
'''


def gen_pp(nx, ni):
    init_zero = _zero_phi_q(nx, ni)
    return PP_TEMPLATE.format(
        nx=nx, ni=ni, init_zero=_ind(init_zero, 4), unpack=_ind(SM_UNPACK, 4),
        pp0=_ind([f"Pp[0, {r}, {c}] = Pf[0, {ui(r, c, nx)}]" for r in range(nx)
                  for c in range(nx)], 4),
        table=_ind(lines_table(nx, ni, "", "dtk", True), 8),
        load_f=_ind(lines_load_packed("pf", "Pf", "k", nx, ""), 8),
        b=_ind(lines_b(nx, ni), 8),
        recompute_a=_ind(lines_pm_from_b(nx, ni, "a", "j"), 8),
        store=_ind(lines_store_sym("a", "Pp", "j", nx, ""), 8))


def lines_b(nx, ni):
    """B = Phi P^+ (P^+ names pf.., B names pb..)."""
    return lines_phi_times(nx, ni, "pf", "pb")


HEADER = '''"""GENERATED by tools/gen_kf_kernels.py -- do not edit; edit the generator and rerun it.

The paper's feedback filter with the small matrix products written out in scalars, one kernel
per state layout: kf4 (4 states, 2 INS: ``paper``), kf5 (5 states, 3 INS: ``paper+bias``,
``loop3``).  Called by fusion.run_filter (see it and the generator's docstring).  P^+ ("Pf")
is packed: the upper triangle row by row, (m, n (n + 1) / 2) -- see fusion.pack_upper.
"""
# flake8: noqa
import numpy as np

from ._kf_prims import (_FASTMATH, _ins_step, _phi_q, njit, FB_A, FB_ALPHA2, FB_BETA, FB_C1,
                        FB_C2, FB_EXT, FB_FIXED, FB_G0, FB_GCONST, FB_HAS_QX, FB_K1, FB_K2,
                        FB_K3, FB_OMEGA, FB_R, FB_SB, FB_V0)

# epoch status codes: core/status.py's Status, written in by the generator (numba compiles
# module-level ints as constants)
''' + "".join(f"{s.name} = {int(s)}\n" for s in Status)

SMOOTHER_HEADER = '''"""GENERATED by tools/gen_kf_kernels.py -- do not edit; edit the generator and rerun it.

The RTS smoother of the paper's feedback filter (core/_kf_unrolled.py) and its P^-
recomputation, the small matrix products written out in scalars, one kernel per state layout
(rts4/pp4, rts5/pp5).  No production path uses them: the filter-peer benchmark does
(benchmarks/feedback_smoother.py), and the tests hold them to the dense reference.
"""
# flake8: noqa
import numpy as np

from baroins_cli.core._kf_prims import (_FASTMATH, _phi_q, njit, SM_A, SM_ALPHA2, SM_BETA,
                                        SM_HAS_QX, SM_OMEGA, SM_SB, SM_USE_PP)
'''


def generate(which: str = "filter") -> str:
    """The source of core/_kf_unrolled.py ("filter") or benchmarks/_kf_smoother.py
    ("smoother")."""
    if which == "filter":
        return "\n".join([HEADER] + [gen_filter(nx, ni) for nx, ni in LAYOUTS])
    parts = [SMOOTHER_HEADER]
    parts += [gen_rts(nx, ni) for nx, ni in LAYOUTS]
    parts += [gen_pp(nx, ni) for nx, ni in LAYOUTS]
    return "\n".join(parts)


if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1] not in ("filter", "smoother"):
        sys.exit("usage: python tools/gen_kf_kernels.py filter|smoother")
    sys.stdout.write(generate(sys.argv[1]))
