#!/usr/bin/env python3
"""Mean depth error over each detected pothole's floor (map points within 0.6 of its true
ellipse, where the rendered floor is flat) next to its max-depth error, by flight height and
pose source, over scripts/benchmark_mapping.sh work dirs. A floor that reads right on average
while its max reads deep says the max's excess is the noise's maximum over the floor.

  benchmarks/mapping/pothole_floor_error.py WORK_DIR [WORK_DIR...]
"""
import collections
import glob
import json
import math
import os
import re
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..', '..', 'tests', 'mapping'))
import numpy as np
from plain_ply_reader import read_ply
out=collections.defaultdict(list)
for work in sys.argv[1:]:
  for st in sorted(glob.glob(work+'/*/flight')):
    st=os.path.dirname(st); fl=os.path.basename(st)
    m=re.search(r'_h([\d.]+)_',fl); h=float(m.group(1)) if m else 3.0
    dmg=json.load(open(st+'/flight/groundtruth/damage.json'))
    for run in ['gt_on','vo_ba_on']:
      sc=json.load(open(f'{st}/{run}/damage_score.json'))
      det={p['id']:p for p in sc['potholes'] if p.get('detected') and p['true_depth_m']>0.03}
      if not det: continue
      c,_=read_ply(f'{st}/{run}/map.ply')
      for p in dmg['potholes']:
        if p['id'] not in det: continue
        cx,cy=p['centre_enu_m'][:2]; a,b=p['semi_axes_m']; t=p.get('orientation_enu_rad',0)
        dx=c['x']-cx; dy=c['y']-cy
        u=(math.cos(t)*dx+math.sin(t)*dy)/a; v=(-math.sin(t)*dx+math.cos(t)*dy)/b
        rho=np.sqrt(u*u+v*v); fl_=rho<0.6
        if fl_.sum()<20: continue
        floor_err=-np.mean(c['scalar_height'][fl_])-p['depth_m']   # + = reads deeper
        out[(h,run)].append((100*floor_err, 100*det[p['id']]['depth_error_m']))
for k in sorted(out):
  v=np.array(out[k]); print(f'height {k[0]:g} m, {k[1]}: {len(v)} potholes, floor mean error {v[:, 0].mean():+.2f} cm, max-depth error {v[:, 1].mean():+.2f} cm')
