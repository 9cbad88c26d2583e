"""Bad-input census of the controller's boundary (issue 12's closing table; issue 16: any model): 54 hostile inputs to the
blob loader, the blob writer, default_config / the config struct, the ctypes binding and the watchdogs.

    .venv/bin/python tools/controller_bad_inputs.py CLONE OUT.json [MODEL [GENERATED_DIR [ROBOT_TOML]]]

MODEL (default: the default model) is the generated model the controller is built for, GENERATED_DIR
the folder it was generated into and ROBOT_TOML a robot.toml with a servo for each of its joints and
its parameters ([models.<name>.<set>]); the cases then use that model's joint count (the blob offsets
follow it).  Needs a clone with the model object (derive.Model) for a MODEL.

CLONE: a checkout to test (e.g. a `git worktree` of an older commit for the "before" column).  Each case
runs in its own subprocess; outcome: named (a ValueError, or a controller fault for the watchdog cases,
naming the field), traceback (another exception), crash (a signal), silent (accepted).  A "named"
message from NumPy internals (e.g. "fp and xp are not of the same length") is not naming the field:
tell them apart by reading OUT.json.  The same cases, asserted, are in tests/test_controller.py."""
import subprocess, sys, json, textwrap
clone = sys.argv[1]
MODEL = sys.argv[3:6]
PRE = textwrap.dedent('''
import sys, struct, math, numpy as np
sys.path.insert(0, %r)
MODEL = %r
from hoap3 import load_robot
import hoap3.controller as hc
from derive import pack_params
from derive import Model as _DefaultModel
SPEC = _DefaultModel.load().spec  # the default model
if MODEL:
    from derive import Model
    model = Model.load(MODEL[0], root=MODEL[1] if len(MODEL) > 1 else None)
    robot = load_robot(MODEL[2]) if len(MODEL) > 2 else load_robot()
    p = robot.model_params(model)
    def default_config(*a, **kw):
        return hc.default_config(model, *a, robot=robot, **kw)
    def trajectory_blob(*a, **kw):
        return hc.trajectory_blob(*a, model=model, **kw)
    Controller = hc.Controller
    N = model.n
else:
    from hoap3.controller import Controller, default_config, trajectory_blob
    p = pack_params(SPEC, load_robot().params())
    N = 3
SB = 24 * N     # bytes per sample
t = np.arange(0, 0.2 + 1e-9, 0.001)
q = np.tile([0.48, -0.93, 0.2] + [0.25] * (N - 3), (t.size, 1)); z = 0 * q
hold = np.zeros(23, dtype=np.int64)
fr = [400, 350, 410, 360]; fl = [380, 340, 390, 350]
def reseal(b):
    from hoap3.controller import blob_checksum
    b = bytearray(b)
    struct.pack_into("<I", b, 60, blob_checksum(b))
    return bytes(b)
def dt_off():
    return 12 if trajectory_blob(t, q, z, z, 0.001)[:8] == b"SUTRAJ01" else 16
def run(ctl, n=400, enc=None):
    st = None
    for k in range(n):
        e = ctl._cmd[:] if enc is None else enc
        fr[k %% 4] += 0.5 if k %% 2 else -0.5; fl[k %% 4] += 0.5 if k %% 2 else -0.5
        s = ctl.step(e if k else hold, fr, fl); st = s
        if s.state != 1: break
    return st
''') % (clone, MODEL)
CASES = {
 # blob header
 "blob dt=1e-300": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); struct.pack_into('<d',b,dt_off(),1e-300); c=Controller(reseal(b),default_config(p),hold); s=run(c,3); print('ACCEPT', s.state)",
 "blob dt=0.1": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); struct.pack_into('<d',b,dt_off(),0.1); c=Controller(reseal(b),default_config(p),hold); s=run(c); print('ACCEPT', s.state)",
 "blob dt=inf": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); struct.pack_into('<d',b,dt_off(),math.inf); c=Controller(reseal(b),default_config(p),hold); s=run(c); print('ACCEPT', s.state)",
 "blob dt=nan": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); struct.pack_into('<d',b,dt_off(),math.nan); c=Controller(reseal(b),default_config(p),hold); s=run(c); print('ACCEPT', s.state)",
 "blob dt header byte, not resealed": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); b[dt_off()+7]^=0x40; c=Controller(bytes(b),default_config(p),hold); s=run(c,3); print('ACCEPT', s.state)",
 "blob count > payload": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); struct.pack_into('<I',b,8,t.size+5); c=Controller(reseal(b),default_config(p),hold); print('ACCEPT')",
 "blob count = 1": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); struct.pack_into('<I',b,8,1); c=Controller(reseal(b[:64+SB]),default_config(p),hold); print('ACCEPT')",
 "blob truncated by 1 byte": "b=trajectory_blob(t,q,z,z,0.001); c=Controller(b[:-1],default_config(p),hold); print('ACCEPT')",
 "blob truncated to 10 bytes": "b=trajectory_blob(t,q,z,z,0.001); c=Controller(b[:10],default_config(p),hold); print('ACCEPT')",
 "blob empty": "c=Controller(b'',default_config(p),hold); print('ACCEPT')",
 "blob bad magic": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); b[0]=88; c=Controller(reseal(b),default_config(p),hold); print('ACCEPT')",
 "blob NaN sample, checksum valid": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); struct.pack_into('<d',b,64+SB*50+8,math.nan); c=Controller(reseal(b),default_config(p),hold); s=run(c); print('ACCEPT', s.state, s.cmd[3])",
 "blob NQ field + 1": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); struct.pack_into('<I',b,44,N+1); c=Controller(reseal(b),default_config(p),hold); print('ACCEPT')",
 "blob Inf sample, checksum valid": "b=bytearray(trajectory_blob(t,q,z,z,0.001)); struct.pack_into('<d',b,64+SB*50,math.inf); c=Controller(reseal(b),default_config(p),hold); s=run(c); print('ACCEPT', s.state, s.cmd[4])",
 # writer
 "writer NaN in q": "q2=q.copy(); q2[5,1]=math.nan; trajectory_blob(t,q2,z,z,0.001); print('ACCEPT')",
 "writer Inf in qdd": "z2=z.copy(); z2[5,1]=math.inf; trajectory_blob(t,q,z,z2,0.001); print('ACCEPT')",
 "writer t not increasing": "t2=t.copy(); t2[[3,4]]=t2[[4,3]]; trajectory_blob(t2,q,z,z,0.001); print('ACCEPT')",
 "writer shape mismatch": "trajectory_blob(t,q[:-3],z,z,0.001); print('ACCEPT')",
 "writer plan 9.3 s": "T=np.arange(0,9.3+1e-9,0.01); Q=np.tile(q[0],(T.size,1)); trajectory_blob(T,Q,0*Q,0*Q,0.001); print('ACCEPT')",
 "writer q of another model's size": "trajectory_blob(t,np.hstack([q,q[:,:1]]),np.hstack([z,z[:,:1]]),np.hstack([z,z[:,:1]]),0.001); print('ACCEPT')",
 "writer dt=nan": "trajectory_blob(t,q,z,z,math.nan); print('ACCEPT')",
 "writer dt=0": "trajectory_blob(t,q,z,z,0.0); print('ACCEPT')",
 # default_config
 **{f"config {k}=nan": f"cfg=default_config(p,{k}=math.nan); c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')"
    for k in ("max_step_deg","tracking_limit_deg","zmp_out_time_s","stale_time_s","seat_off_s","start_blend_s","period_s")},
 **{f"config {k}=-1": f"cfg=default_config(p,{k}=-1.0); c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')"
    for k in ("max_step_deg","tracking_limit_deg","zmp_out_time_s","stale_time_s")},
 "config zmp_window nan": "cfg=default_config(p,zmp_window=(math.nan,0.06)); c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')",
 "config params NaN": "p2=np.array(p,dtype=float); p2[2]=math.nan; cfg=default_config(p2); c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')",
 "config struct fsr_max=nan": "cfg=default_config(p); cfg.fsr_max=math.nan; c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')",
 "config struct fsr_min>fsr_max": "cfg=default_config(p); cfg.fsr_min=5000.0; c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')",
 "config struct threshold nan": "cfg=default_config(p); cfg.fsr_left.threshold=math.nan; c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')",
 "config struct theta_lo>hi": "cfg=default_config(p); cfg.theta_lo[1]=1.0; c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')",
 "config struct servo column 23": "cfg=default_config(p); cfg.servo_col[1]=23; c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')",
 "config struct servo column twice": "cfg=default_config(p); cfg.servo_col[1]=cfg.servo_col[0]; c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')",
 "config struct servo counts_per_deg nan": "cfg=default_config(p); cfg.servo_counts_per_deg[0]=math.nan; c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')",
 "config struct encoder_limit<0": "cfg=default_config(p); cfg.encoder_limit=-5; c=Controller(trajectory_blob(t,q,z,z,0.001),cfg,hold); print('ACCEPT')",
 # hold / binding
 "hold NaN": "h=hold.astype(float); h[3]=math.nan; c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p),h); print('ACCEPT')",
 "hold wrong length 22": "c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p),hold[:22]); print('ACCEPT')",
 "hold 2**32+5": "h=[0]*23; h[3]=2**32+5; c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p),h); print('ACCEPT')",
 "encoder 2**32+5 at step": "c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p),hold); e=[0]*23; e[7]=2**32+5; s=c.step(e,fr,fl); print('ACCEPT', s.state)",
 "encoder NaN at step": "c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p),hold); e=[0.0]*23; e[7]=math.nan; s=c.step(e,fr,fl); print('ACCEPT', s.state)",
 "fsr wrong length at step": "c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p),hold); s=c.step([0]*23,fr[:3],fl); print('ACCEPT', s.state)",
 # watchdog gaps
 "l_knee = -30000": "c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p,start_blend_s=0.0,max_step_deg=90.0),hold); s=c.step(hold,fr,fl); e=s.cmd.copy(); e[13]=-30000; s=c.step(e,fr,fl); print('ACCEPT' if s.diag.fault==0 else 'FAULT', s.diag.fault)",
 "r_knee = -20000 (inside the +-41800 limit, outside the knee's range)": "c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p,start_blend_s=0.0,max_step_deg=90.0,tracking_limit_deg=90.0),hold); s=c.step(hold,fr,fl); e=s.cmd.copy(); e[3]=-20000; s=c.step(e,fr,fl); print('ACCEPT' if s.diag.fault==0 else 'FAULT', s.diag.fault)",
 "l_knee tracking 15 deg off": "c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p,start_blend_s=0.0,max_step_deg=90.0),hold); s=c.step(hold,fr,fl); e=s.cmd.copy(); e[13]-=209*15; s=c.step(e,fr,fl); print('ACCEPT' if s.diag.fault==0 else 'FAULT', s.diag.fault)",
 "encoder INT32_MIN": "c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p),hold); e=[0]*23; e[3]=-2**31; s=c.step(e,fr,fl); print('ACCEPT' if s.diag.fault==0 else 'FAULT', s.diag.fault)",
 "left foot frozen": "c=Controller(trajectory_blob(t,q,z,z,0.001),default_config(p,start_blend_s=0.0,max_step_deg=90.0,seat_off_s=100.0),hold)\nfor k in range(150):\n  fr[k%4]+=0.5 if k%2 else -0.5\n  s=c.step(c._cmd[:] if k else hold, fr, [380,340,390,350])\nprint('ACCEPT' if s.diag.fault==0 else 'FAULT', s.diag.fault)",
}
res = {}
for name, body in CASES.items():
    try:
        p = subprocess.run([sys.executable, "-c", PRE + body], capture_output=True, text=True, timeout=120, cwd=clone)
    except subprocess.TimeoutExpired:
        res[name] = "hang"; continue
    out, err = p.stdout.strip(), p.stderr.strip()
    if p.returncode < 0:
        kind = f"crash (signal {-p.returncode})"
    elif "ACCEPT" in out:
        kind = "silent: " + out.splitlines()[-1]
    elif "FAULT" in out:
        kind = "named: " + out.splitlines()[-1]
    elif p.returncode and err.splitlines()[-1].split(":")[0].split(".")[-1] in ("ValueError", "BlobError"):
        kind = "named: " + err.splitlines()[-1][:150]
    else:
        kind = "traceback: " + (err.splitlines()[-1][:150] if err else out)
    res[name] = kind
    print(f"{name:55s} {kind}", flush=True)
json.dump(res, open(sys.argv[2], "w"), indent=1)
