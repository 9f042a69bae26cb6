# Sums the eval reports (*.eval.json) of one or more folders (pooled, e.g. two --seed runs of one set): segmentation and detection P/R, type accuracy, median ADD-S.
import json,sys,glob,os
outs=sys.argv[1:]; out=outs[0]
S=dict(tp=0,np=0,nt=0); D=dict(tp=0,stp=0,np=0,nt=0); V=dict(tp=0,np=0,nt=0); tm=[];ta=[]; n=0
for f in sorted(g for o in outs for g in glob.glob(o+'/*.eval.json')):
    try: d=json.load(open(f))
    except Exception as e: print('bad',f,open(f.replace('.eval.json','.eval.err')).read()[:300]); continue
    s=d['segmentation']; p=d['pose']; n+=1
    S['tp']+=s['true_positives']; S['np']+=s['predicted_instances']-s.get('predicted_on_small',0); S['nt']+=s['truth_instances']
    D['tp']+=p['correct']['true_positives']; D['stp']+=p['strictly_correct']['true_positives']; D['np']+=p['predicted_blocks']; D['nt']+=p['truth_blocks']
    if p.get('correct_visible'):
        V['tp']+=p['correct_visible']['true_positives']; V['nt']+=p['visible_truth_blocks']
        V['np']+=p['predicted_blocks']-p['predicted_on_small']
    if p.get('type_accuracy') is not None: ta.append((p['type_accuracy'],p['matched']))
    if p.get('add_s_mm'): tm.append(p['add_s_mm']['median'])
r=lambda a,b: 100*a/max(b,1)
print(f"{os.path.basename(out)}: {n} scenes | seg P {r(S['tp'],S['np']):.1f} R {r(S['tp'],S['nt']):.1f} | det P {r(D['tp'],D['np']):.1f} R {r(D['tp'],D['nt']):.1f} | det≥50 P {r(V['tp'],V['np']):.1f} R {r(V['tp'],V['nt']):.1f} | strict P {r(D['stp'],D['np']):.1f} R {r(D['stp'],D['nt']):.1f} | type {100*sum(a*m for a,m in ta)/max(1,sum(m for a,m in ta)):.1f} | ADD-S med {sorted(tm)[len(tm)//2] if tm else float('nan'):.1f} mm | truth {D['nt']} pred {D['np']} | right {V['tp']} false {V['np']-V['tp']}")
