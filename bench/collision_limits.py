"""How much the collision spheres limit a hand: with and without them, on several objects.

    python bench/collision_limits.py [--hand icub] [--starts 42] [--mu 0.9] [--ratio 0.22]

Grasps found without spheres are still checked against the real hand (with its spheres),
so the difference is the share of optima that put phalanges or palm inside the object.
"""

from __future__ import annotations

import argparse
import dataclasses


from graspdb.builder.program import ProgramOptions, TrialParams
from graspdb.builder.starts import paper_starts
from graspdb.builder.synth import program_for
from graspdb.builder.verify import verify_grasp
from graspdb.hands import load_hand
from graspdb.objects.registry import BUILTIN_OBJECTS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hand", default="icub")
    ap.add_argument("--starts", type=int, default=42)
    ap.add_argument("--mu", type=float, default=0.9)
    ap.add_argument("--ratio", type=float, default=0.22)
    args = ap.parse_args()
    real = load_hand(args.hand)
    bare = dataclasses.replace(real, spheres=())
    weight = real.weight_for_ratio(args.ratio)
    trial = TrialParams(args.mu, weight)
    print(f"{args.hand}, mu {args.mu}, weight {weight:.3g} N, {args.starts} starts")
    for name, make in BUILTIN_OBJECTS.items():
        obj = make()
        starts = paper_starts(obj.bounding_radius, palm_normal=real.palm_normal,
                              n=args.starts)
        line = []
        for label, hand in (("with spheres", real), ("without", bare)):
            prog = program_for(hand, type(obj), len(obj.params), ProgramOptions())
            ok_self = ok_real = 0
            for s in starts:
                sol = prog.solve(prog.initial_guess(s.position, s.quaternion), trial, obj)
                args_v = (obj, sol.position, sol.quaternion, sol.q, sol.forces, args.mu, weight)
                ok_self += verify_grasp(hand, *args_v).ok
                ok_real += verify_grasp(real, *args_v).ok
            line.append(f"{label}: {ok_real} verified on the real hand"
                        + ("" if hand is real else f" ({ok_self} if spheres are ignored)"))
        print(f"  {name:9s} {obj.to_dict()['a']:.3f}/{obj.to_dict()['b']:.3f}/"
              f"{obj.to_dict()['c']:.3f} m: " + "; ".join(line))


if __name__ == "__main__":
    main()
