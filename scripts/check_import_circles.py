#!/usr/bin/env python3
"""Fails when two modules of a crate import each other (parent and child excepted).

Reads every crate's src/ tree, skips comments and #[cfg(test)] code, and resolves crate:: and
super:: paths to modules. Run from the repository root: python3 scripts/check_import_circles.py"""
import sys
import re,os,glob
def modpath(root, f, crate):
    rel=os.path.relpath(f, root)[:-3]
    parts=rel.split('/')
    if parts[-1] in ('mod','lib'): parts=parts[:-1]
    return '::'.join([crate]+parts)
found = 0
for root,crate in [('src','crate'),('adapters/src','crate'),('mock-hw/src','crate'),('controller/src','crate')]:
    files=glob.glob(root+'/**/*.rs', recursive=True)
    mods={modpath(root,f,crate):f for f in files}
    deps={}
    for m,f in mods.items():
        s=open(f).read()
        s=s.split('#[cfg(test)]')[0]
        s='\n'.join(l for l in s.split('\n') if not l.strip().startswith('//'))
        refs=set()
        for r in re.findall(r'\bcrate::([a-z_]+(?:::[a-z_]+)*)', s):
            parts=r.split('::')
            for k in range(len(parts),0,-1):
                cand='crate::'+'::'.join(parts[:k])
                if cand in mods and cand!=m:
                    refs.add(cand); break
        isdir=os.path.basename(mods[m]) in ('mod.rs','lib.rs')
        parent=m if isdir else m.rsplit('::',1)[0]
        if isdir: parent=m.rsplit('::',1)[0]
        for r in re.findall(r'\bsuper::([a-z_]+)', s):
            cand=parent+'::'+r
            if cand in mods and cand!=m: refs.add(cand)
        deps[m]=refs
    for a in deps:
        for b in deps[a]:
            if a in deps.get(b,()) and a<b:
                if b.startswith(a+'::') or a.startswith(b+'::'): continue
                print(f"{root}: {a} <-> {b}"); found += 1
print(f"import circles: {found}")
sys.exit(1 if found else 0)
