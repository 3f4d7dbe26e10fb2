"""Paired check of fit's aircraft case (docs/benchmarks.md): on the very baro-error draws of
``benchmarks/fit_coverage.py``'s aircraft2h seeds 0-79 (the simulator's own baro_error_m), the
ideal estimator (Whittle ML of the baro error alone, true altitude known) against fit's
estimates from benchmarks/results/fit_coverage.json and fit_coverage_from40.json.

    python benchmarks/gm_whittle_paired.py      # ~10 min on two cores; prints one table

Per parameter: the Whittle estimator's scatter, interval sd and z spread; fit's; their
correlation over the seeds and the sd of their difference (what the rest of the pipeline adds).
"""
import json
import math
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from multiprocessing import get_context
def job(seed):
    import numpy as np
    from scipy.optimize import minimize
    from benchmarks.fit_coverage import CASES
    from baroins_cli.sim.simulator import simulate
    kw=dict(CASES["aircraft2h"]); prof=kw.pop("profile"); dur=kw.pop("duration_s")
    r=simulate(prof,dur,seed=seed,**kw)
    y=np.asarray(r.truth.baro_error_m,float); n=len(y); dt=0.1
    kk=np.minimum(np.arange(n),n-np.arange(n))
    per=np.abs(np.fft.fft(y-y.mean()))**2/n
    def nll(u):
        s2,b,w,wn=np.exp(u); R=s2*np.exp(-b*kk*dt)*np.cos(w*kk*dt); R[0]+=wn*wn
        f=np.real(np.fft.fft(R))
        if np.any(f[1:]<=0): return 1e30
        return 0.5*np.sum(np.log(f[1:])+per[1:]/f[1:])
    u0=np.log([100,0.04,0.17,10.0])
    uh=minimize(nll,u0,method="L-BFGS-B",options=dict(ftol=1e-12,gtol=1e-8)).x
    h=1e-3; H=np.zeros((4,4))
    for i in range(4):
        for j in range(4):
            ei,ej=np.eye(4)[i]*h,np.eye(4)[j]*h
            H[i,j]=(nll(uh+ei+ej)-nll(uh+ei-ej)-nll(uh-ei+ej)+nll(uh-ei-ej))/(4*h*h)
    return seed, uh.tolist(), np.sqrt(np.diag(np.linalg.inv(H))).tolist()
if __name__=="__main__":
    with get_context("spawn").Pool(2) as p: out=list(p.imap(job, range(80)))
    rs=json.load(open(REPO / 'benchmarks/results/fit_coverage.json'))['aircraft2h']+json.load(open(REPO / 'benchmarks/results/fit_coverage_from40.json'))['aircraft2h']
    fit={r['seed']:r for r in rs}
    names=['sigma2_m2','beta_per_s','omega_rad_per_s','white_noise_std_m']
    for i,k in enumerate(names):
        lw=np.array([o[1][i]-math.log(fit[o[0]]['params'][k]['true']) for o in out]); sw=np.array([o[2][i] for o in out])
        lf=np.array([math.log(fit[o[0]]['params'][k]['value']/fit[o[0]]['params'][k]['true']) for o in out])
        sf=np.array([math.log(fit[o[0]]['params'][k]['ci95'][1]/fit[o[0]]['params'][k]['ci95'][0])/3.92 for o in out])
        print(f"{k:18s} whittle: emp sd {lw.std(ddof=1):.4f} int sd {np.median(sw):.4f} z sd {(lw/sw).std(ddof=1):.2f} | fit: emp sd {lf.std(ddof=1):.4f} int sd {np.median(sf):.4f} z sd {(lf/sf).std(ddof=1):.2f} | corr {np.corrcoef(lw,lf)[0,1]:.3f} sd(diff) {np.std(lf-lw,ddof=1):.4f}")
