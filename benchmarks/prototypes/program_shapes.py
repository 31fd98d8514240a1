"""Times one program shape of the walk: for comparing the package with ``unrolled_state.diff`` applied and not.

    python benchmarks/prototypes/program_shapes.py one|vmap|jvp|vmap_jvp [--time 0.3] [--float32] [--sharp]

One walk of the improved pothole strategy on the Fig. 5 layout at W = 0.22 m (the width-derivative test's
walk, on Fig. 5's ground), float64 and the smooth contact model unless told otherwise, ``--time`` seconds
of walking. ``one``: ``jax.jit(afcjax.walk)``; ``vmap``: ``jax.vmap(walk)`` over 5 widths 1e-6 m apart;
``jvp``: forward-mode derivative of the final hip x in the pothole width; ``vmap_jvp``: that over the 5
widths (what ``afcjax.tune.sensitivity.derivatives`` compiles). Prints the second call's seconds
(benchmarks/RESULTS.md, session 17).
"""
from __future__ import annotations

import argparse
import time

import jax


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("shape", choices=("one", "vmap", "jvp", "vmap_jvp"))
    ap.add_argument("--time", type=float, default=0.3, help="seconds of walking")
    ap.add_argument("--float32", action="store_true")
    ap.add_argument("--sharp", action="store_true", help="the sharp contact model instead of the smooth one")
    args = ap.parse_args()
    if not args.float32:
        jax.config.update("jax_enable_x64", True)

    import afcjax
    from afcjax.control.strategy import PotholeStrategy
    from afcjax.paper import reproduce

    sim = afcjax.SimConfig(contact_model="sharp" if args.sharp else "smooth")
    run = afcjax.RunConfig(policy=PotholeStrategy(), sim=sim, max_cycles=8, max_time=args.time)
    case = next(p for label, p in reproduce.fig5_cases((0.22,)) if label["variant"] == "both")

    def final_x(p, widen):
        terrain = p.terrain.replace(pothole_end=p.terrain.pothole_end + widen)
        return afcjax.walk(p.replace(terrain=terrain), run).q[0]

    derivative = lambda p: jax.jvp(lambda e: final_x(p, e), (0.0,), (1.0,))
    batch = afcjax.stack([case.replace(terrain=case.terrain.replace(pothole_end=case.terrain.pothole_end + 1e-6 * i))
                          for i in range(5)])
    fn, arg = {
        "one": (lambda p: final_x(p, 0.0), case),
        "vmap": (jax.vmap(lambda p: final_x(p, 0.0)), batch),
        "jvp": (derivative, case),
        "vmap_jvp": (jax.vmap(derivative), batch),
    }[args.shape]
    fn = jax.jit(fn)
    jax.block_until_ready(fn(arg))
    start = time.perf_counter()
    jax.block_until_ready(fn(arg))
    print(f"{args.shape}: {time.perf_counter() - start:.2f} s")


if __name__ == "__main__":
    main()
