import re,statistics as st,sys
d={}
pending=None
for l in open(sys.argv[1]).read().splitlines():
    if not l.startswith('PH'): continue
    kv=dict(re.findall(r'(\w+)=([\d.]+)',l))
    if 'disc_serial' in kv: pending=float(kv['disc_serial']); continue
    th=kv.pop('threads')
    for k,v in kv.items(): d.setdefault((th,k),[]).append(float(v))
for k in sorted(d): print(k, 'median %.2f ms n=%d'%(st.median(d[k]),len(d[k])))
