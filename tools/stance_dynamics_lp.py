#!/usr/bin/env python3
"""A necessary condition for crossing contact patch k of a terrain (diagnostic, docs/evaluation.md):
the double support onto patch k, single support on it, the double support off it and the next single
support, with the centroidal dynamics (forward Euler, the friction pyramid on each foot's total
force, the CoM and velocity bounds) but WITHOUT the angular momentum (a relaxation), fixed phase
durations on a grid, and any start state. Maximises a margin on the kinematic rows (here each row
is normalised over all its coefficients, foot coordinates included, so the values differ a little
from `lgrhp terrain stances`). Negative for every duration: no plan can cross patch k.

usage: python3 tools/stance_dynamics_lp.py TERRAIN.json...   (numpy, scipy; ~30 s per terrain)
"""
import json, sys, itertools, numpy as np
from scipy.optimize import linprog
from scipy.sparse import lil_matrix, csr_matrix
from pathlib import Path
K = json.load(open(Path(__file__).resolve().parent.parent / 'crates/ocp/data/talos_kinematics_polytopes.json'))
A = lambda k: np.array(K[k], dtype=float)
KC = {'L': (A('K_CoM_in_Left_Contact'), A('k_CoM_in_Left_Contact')), 'R': (A('K_CoM_in_Right_Contact'), A('k_CoM_in_Right_Contact'))}
Q = {('R','L'): (A('Q_Right_Contact_in_Left_Contact'), A('q_Right_Contact_in_Left_Contact')),
     ('L','R'): (A('Q_Left_Contact_in_Right_Contact'), A('q_Left_Contact_in_Right_Contact'))}
M, G, MU = 95.0, 9.80665, 0.3
def frame(P):
    P = np.array(P); u = P[3]-P[2]; v = P[1]-P[2]
    lu, lv = np.linalg.norm(u), np.linalg.norm(v); tx, ty = u/lu, v/lv
    n = np.cross(tx, ty); return dict(o=P[2], R=np.column_stack([tx, ty, n]), M=np.column_stack([tx, ty]), lu=lu, lv=lv)
def crossable(patches, side, phases, want_x=None):
    """patches: dict name->(frame, side); phases: list of (contacts(tuple of names), duration, nint)."""
    names = list(patches)
    idx = {}; nv = 0
    for nm in names: idx[nm] = nv; nv += 2
    nk = sum(p[2] for p in phases) + 1
    ic = nv; nv += 3*nk; iv = nv; nv += 3*nk
    fidx = []  # per interval: dict contact->var index
    for (con, d, ni) in phases:
        for _ in range(ni):
            dd = {}
            for c in con: dd[c] = nv; nv += 3
            fidx.append((dd, d/ni, con))
    isl = nv; nv += 1
    rows, rhs, eqr, eqb = [], [], [], []
    def ub(coef, b, margin=True):
        coef = dict(coef); nrm = np.sqrt(sum(v*v for k, v in coef.items()))
        if margin: coef[isl] = coef.get(isl, 0) + nrm
        rows.append(coef); rhs.append(b)
    def eq(coef, b): eqr.append(dict(coef)); eqb.append(b)
    def foot_lin(nm):  # p = o + M ab
        f = patches[nm][0]; return f['o'], f['M'], idx[nm]
    # knot contacts
    knot_con = []
    for (con, d, ni) in phases: knot_con += [con]*ni
    knot_con.append(phases[-1][0])
    for k in range(nk):
        for nm in knot_con[k]:
            f, s = patches[nm]; Kf, kf = KC[s]; Gm = Kf @ f['R'].T
            o, Mm, j = foot_lin(nm)
            for g, kk in zip(Gm, kf):
                c = {ic+3*k+i: g[i] for i in range(3)}
                gm = g @ Mm; c[j] = -gm[0]; c[j+1] = -gm[1]
                ub(c, kk + g @ o)
            h = f['R'][:, 2]; hm = h @ Mm
            c = {ic+3*k+i: h[i] for i in range(3)}; c[j] = -hm[0]; c[j+1] = -hm[1]
            ub(c, 0.8 + h @ o); ub({a: -b for a, b in c.items()}, -0.6 - h @ o)
    # dynamics
    for k, (dd, h, con) in enumerate(fidx):
        for i in range(3):
            eq({ic+3*(k+1)+i: 1, ic+3*k+i: -1, iv+3*k+i: -h}, 0)
            c = {iv+3*(k+1)+i: 1, iv+3*k+i: -1}
            for nm, j in dd.items(): c[j+i] = -h/M
            eq(c, -h*G if i == 2 else 0)
        for nm, j in dd.items():
            R = patches[nm][0]['R']; tx, ty, n = R[:, 0], R[:, 1], R[:, 2]
            ub({j+i: -n[i] for i in range(3)}, 0, margin=False)
            for t in (tx, ty):
                ub({j+i: t[i]-MU*n[i] for i in range(3)}, 0, margin=False)
                ub({j+i: -t[i]-MU*n[i] for i in range(3)}, 0, margin=False)
    # relative feet between consecutive different-side patches
    for a, b in zip(names, names[1:]):
        for (w, s_) in ((a, b), (b, a)):
            sw, ss = patches[w][1], patches[s_][1]
            Qm, qv = Q[(sw, ss)]; Gm = Qm @ patches[s_][0]['R'].T
            ow, Mw, jw = foot_lin(w); os_, Ms, js = foot_lin(s_)
            for g, qq in zip(Gm, qv):
                gw, gs = g @ Mw, g @ Ms
                ub({jw: gw[0], jw+1: gw[1], js: -gs[0], js+1: -gs[1]}, qq - g @ ow + g @ os_)
    bounds = [None]*nv
    for nm in names:
        f = patches[nm][0]; j = idx[nm]
        bounds[j] = (0.11, f['lu']-0.11); bounds[j+1] = (0.06, f['lv']-0.06)
    for k in range(nk):
        bounds[ic+3*k] = (0, 50); bounds[ic+3*k+1] = (-1, 1); bounds[ic+3*k+2] = (-5, 5)
        bounds[iv+3*k] = (0, 1.5); bounds[iv+3*k+1] = (-1.5, 1.5); bounds[iv+3*k+2] = (-1.5, 1.5)
    for i in range(nv):
        if bounds[i] is None: bounds[i] = (None, None)
    bounds[isl] = (None, 0.2)
    def mat(rs):
        m = lil_matrix((len(rs), nv))
        for r, c in enumerate(rs):
            for j, v in c.items(): m[r, j] = v
        return csr_matrix(m)
    cost = np.zeros(nv); cost[isl] = -1
    res = linprog(cost, A_ub=mat(rows), b_ub=np.array(rhs), A_eq=mat(eqr), b_eq=np.array(eqb), bounds=bounds, method='highs')
    return (res.x[isl] if res.status == 0 else None), res
def check(P, k, grid=True):
    sides = {k-1: 'L', k: 'R', k+1: 'L'} if k % 2 == 1 else {k-1: 'R', k: 'L', k+1: 'R'}
    pt = {f'p{j}': (frame(P[j]), sides[j]) for j in (k-1, k, k+1)}
    a, b, c = f'p{k-1}', f'p{k}', f'p{k+1}'
    best = None
    for da, s1, db in itertools.product([0.1, 0.4, 0.7, 1.0], [0.7, 0.95, 1.2], [0.1, 0.4, 0.7, 1.0]):
        phases = [((a, b), da, 16), ((b,), s1, 8), ((b, c), db, 16), ((c,), 0.7, 8)]
        m, _ = crossable(pt, None, phases)
        if m is not None and (best is None or m > best[0]): best = (m, da, s1, db)
    return best
if __name__ == '__main__':
    for fn in sys.argv[1:]:
        t = json.load(open(fn)); P = t['patches']
        print(fn.split('/')[-1], 'slope(5):', check(P, 5), ' control(3):', check(P, 3), flush=True)
