#!/usr/bin/env python3
"""Process CPU per keyframe of pavemap fuse with motion stereo on vs off, from a benchmark_mapping.sh
work dir: fuse_cpu_per_keyframe.py WORK/FLIGHT... (reads {gt,vo_ba}_{on,off}_fuse.log, /usr/bin/time -v)."""
import re,sys,json,os
for base in sys.argv[1:]:
    out={}
    for m in ('on','off'):
        for src in ('gt','vo_ba'):
            log=f'{base}/{src}_{m}_fuse.log'
            if not os.path.exists(log): continue
            t=open(log).read()
            u=re.search(r'User time \(seconds\): ([\d.]+)',t); s=re.search(r'System time \(seconds\): ([\d.]+)',t); w=re.search(r'Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)',t)
            if not u: continue
            kf=json.load(open(f'{base}/{src}_{m}/fuse_report.json'))['summary']['num_keyframes']
            out[(src,m)]=(float(u.group(1))+float(s.group(1)),kf)
    for src in ('gt','vo_ba'):
        if (src,'on') in out and (src,'off') in out:
            on,kf=out[(src,'on')]; off,_=out[(src,'off')]
            print(f'{os.path.basename(base)} {src}: CPU on {on:.1f} s off {off:.1f} s, {kf} KF: {1000*on/kf:.0f} vs {1000*off/kf:.0f} ms CPU/KF, motion stereo +{1000*(on-off)/kf:.0f} ms CPU/KF')
