"""CartPole-v1, hybrid: the critic/multiplier choices of eq. 21 compared (3 seeds, 100k steps,
otherwise the shipped preset). Run: python bench/validate/benchmarks/cartpole_multipliers.py"""
import sys, pathlib; sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[3]))
import sys, time, agents, numpy as np, json
out=[]
for name, ov in [("critic q, multiplier q (eq. 21 as written)", {"critic":"q","multiplier":"q"}),
                 ("critic q, multiplier q - V", {"critic":"q","multiplier":"q-v"}),
                 ("critic q, normalised q - V", {"critic":"q","multiplier":"normalized"}),
                 ("critic V (GAE), multiplier q = GAE return", {"critic":"v","multiplier":"q"}),
                 ("critic V (GAE), multiplier q - V = GAE advantage", {"critic":"v","multiplier":"q-v"}),
                 ("critic V (GAE), normalised advantage (preset)", {})]:
    for seed in range(3):
        first=[None]
        def cb(st):
            if first[0] is None:
                r=agents.evaluate(st.policy(), episodes=100)
                if r.mean()>=475: first[0]=st.steps
            return False
        cap={}
        def cb2(st):
            cap["p"]=st.policy(); return cb(st)
        r=agents.train("CartPole-v1","hybrid",seed=seed,steps=100_000,progress=False,tensorboard=False,overrides=ov,callback=cb2,callback_every=8192)
        e=agents.evaluate(cap["p"], episodes=100).mean()
        out.append({"variant":name,"seed":seed,"first475":first[0],"final_eval":float(e),"last100_train":float(np.mean(r.episode_returns[-100:]))})
        print(out[-1], flush=True)
json.dump(out, open(pathlib.Path(__file__).with_suffix(".json"),"w"), indent=1)
